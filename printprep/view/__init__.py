"""``printprep view`` and the QA report's 3D view.

=====================  ==============================================================================
explorer.py             the input triangulated once; meshes at the alphas the page asks for; the export
server.py              the local web server (loopback only) and its JSON API
payload.py             the binary the viewer draws (a mesh with per-face layers, a cloud's points)
embed.py               the same viewer inlined in the QA report (one self-contained HTML file)
static/                the page, and ``viewer.min.js``: three.js and printprep's viewer, bundled by ``js/build.sh``
js/                    the viewer's source, the npm versions it is built from (package-lock.json)
=====================  ==============================================================================
"""

from printprep.view.explorer import Explorer
from printprep.view.server import make_server

__all__ = ["Explorer", "make_server"]
