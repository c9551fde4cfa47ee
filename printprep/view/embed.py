"""The QA report's 3D view: the viewer bundle and the part inlined in the page, so that the report stays one
self-contained HTML file that works offline. The part is the report's analysis copy (at most
``printer.THICKNESS_FACES`` faces: larger parts are decimated, as for the wall-thickness measure), with its
faces coloured by overhang and by wall thickness on demand.
"""

from __future__ import annotations

import base64
import json
from html import escape

import numpy as np

from printprep.mesh import Mesh
from printprep.view.payload import mesh_payload
from printprep.view.server import STATIC

__all__ = ["face_layers", "viewer_html", "viewer_payload"]


def face_layers(overhang: np.ndarray, thickness_mm: np.ndarray | None, min_wall_mm: float) -> dict[str, np.ndarray]:
    """Per-face values 0-255: overhang (255: needs support), thickness (0 at 0 mm to 255 at twice the minimum wall)."""
    layers = {"overhang": np.where(np.asarray(overhang, float) > 0.5, 255, 0).astype(np.uint8)}
    if thickness_mm is not None:
        t = np.asarray(thickness_mm, float) / max(2 * min_wall_mm, 1e-9)
        layers["thickness"] = np.round(255 * np.clip(np.nan_to_num(t, nan=1.0), 0, 1)).astype(np.uint8)
    return layers


def viewer_payload(mesh: Mesh, layers: dict[str, np.ndarray]) -> str:
    """The mesh and its layers as base64, for ``viewer_html``."""
    return base64.b64encode(mesh_payload(mesh, layers)).decode("ascii")


def _script(text: str) -> str:
    return text.replace("</script", "<\\/script").replace("<!--", "<\\!--")


def viewer_html(payload_b64: str, caption: str, layers: dict[str, str]) -> str:
    """The report's section: the viewer, the layer switch (``layers``: name -> label) and the inline data."""
    bundle = (STATIC / "viewer.min.js").read_text(encoding="utf-8")
    choices = [("plain", "plain")] + list(layers.items())
    radios = "".join(
        f"<label><input type='radio' name='pp3d-layer' value='{escape(k)}'{' checked' if k == 'plain' else ''}> {escape(v)}</label> "
        for k, v in choices)
    boot = (
        "(function(){var b=atob(" + json.dumps(payload_b64) + "),u=new Uint8Array(b.length);"
        "for(var i=0;i<b.length;i++)u[i]=b.charCodeAt(i);"
        "var v=printprepViewer.create(document.getElementById('pp3d'),{background:'#ffffff'});v.setMesh(u.buffer);"
        "document.querySelectorAll('input[name=pp3d-layer]').forEach(function(r){r.addEventListener('change',function(){v.setLayer(r.value);});});"
        "window.printprepReportViewer=v;})();"
    )
    return (
        "<h2>3D view</h2>"
        f"<div class='sub'>{escape(caption)} Drag to turn it, wheel to zoom, right-drag to pan. Colour: {radios}</div>"
        "<div id='pp3d' style='height:520px;background:#fff;border:1px solid #dde1e7;border-radius:6px;margin:6px 0'></div>"
        f"<script>{_script(bundle)}</script><script>{_script(boot)}</script>"
    )
