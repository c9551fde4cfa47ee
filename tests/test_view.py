"""`printprep view` and the report's 3D view: the server's API and its refusals, and the page driven in a real
headless Chromium (Debian's chromium and chromium-driver, through Selenium; skipped with the reason when the
browser is not installed: `scripts/install-browser` installs it)."""

from __future__ import annotations

import http.client
import json
import shlex
import shutil
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from printprep.view import Explorer, make_server
from printprep.view.payload import mesh_payload

from conftest import EXAMPLE, invoke

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")


@pytest.fixture
def served(tmp_path: Path):
    """A view of the bundled kitten scan on a free port; yields (explorer, port, folder)."""
    source = tmp_path / "kitten.xyz"
    shutil.copy(EXAMPLE, source)
    explorer = Explorer(source, tmp_path / "kitten.stl")
    server = make_server(explorer)
    explorer.start()
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
    thread.start()
    try:
        yield explorer, server.server_address[1], tmp_path
    finally:
        server.shutdown()
        server.server_close()
        explorer.close()


def _call(port: int, method: str, path: str, body: object = None, headers: dict[str, str] | None = None) -> tuple[int, bytes]:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
    data = None if body is None else (body if isinstance(body, bytes) else json.dumps(body).encode())
    h = {"Content-Type": "application/json"} if body is not None else {}
    h.update(headers or {})
    conn.request(method, path, body=data, headers=h)
    reply = conn.getresponse()
    return reply.status, reply.read()


def _wait_job(port: int, job_id: int, timeout: float = 120) -> dict:
    end = time.time() + timeout
    while time.time() < end:
        status, body = _call(port, "GET", f"/api/job/{job_id}")
        job = json.loads(body)
        assert status == 200, job
        if job["state"] in ("done", "failed"):
            return job
        time.sleep(0.1)
    raise AssertionError(f"job {job_id} did not finish")


def _first_job(port: int) -> dict:
    for _ in range(600):
        state = json.loads(_call(port, "GET", "/api/state")[1])
        if state["latest"] is not None:
            return _wait_job(port, state["latest"]["id"])
        time.sleep(0.1)
    raise AssertionError("no first job")


def _cli_mesh(runner, command: str, tmp_path: Path) -> tuple[Path, str]:
    """Run the page's command (its -o replaced by a file of our own) and return (file, stdout)."""
    args = shlex.split(command)
    assert args[:2] == ["printprep", "mesh"]
    target = tmp_path / "cli.stl"
    args[args.index("-o") + 1] = str(target)
    res = invoke(runner, *args[1:])
    assert res.exit_code in (0, 3), res.output
    return target, res.output


def _faces_line(output: str) -> int:
    line = next(ln for ln in output.splitlines() if ln.startswith("surface"))
    return int(line.split()[1])


# ---------------------------------------------------------------- the server


def test_the_served_meshes_are_what_printprep_mesh_writes(served, runner) -> None:
    explorer, port, tmp = served
    first = _first_job(port)
    assert first["state"] == "done" and first["alpha"] == "auto"
    state = json.loads(_call(port, "GET", "/api/state")[1])
    rungs = state["marks"]["rungs"]
    assert len(rungs) >= 2 and set(state["marks"]["rules"]) == {"auto", "median", "all-points", "one-region"}
    spec = state["spectrum"]
    assert spec["min"] <= min(rungs) and max(rungs) <= spec["max"]
    # another rung, the paper's surface: the figures and the export are the command line's
    alpha = repr(rungs[-1])
    status, body = _call(port, "POST", "/api/mesh", {"alpha": alpha, "solid": False})
    assert status == 200, body
    job = _wait_job(port, json.loads(body)["id"])
    assert job["state"] == "done", job
    info = json.loads(_call(port, "GET", f"/api/job/{job['id']}")[1])
    assert "--paper" not in info["command"] and f"--alpha {alpha}" in info["command"]
    cli_file, cli_out = _cli_mesh(runner, info["command"], tmp)
    assert job["figures"]["faces"] == _faces_line(cli_out) != first["figures"]["faces"]
    status, body = _call(port, "POST", "/api/export", {"job": job["id"], "name": "chosen.stl"})
    assert status == 200, body
    wrote = Path(json.loads(body)["wrote"])
    assert wrote == tmp / "chosen.stl" and wrote.read_bytes() == cli_file.read_bytes()
    # the mesh the page draws is that mesh (vertices centred, faces as written)
    _, payload = _call(port, "GET", f"/api/job/{job['id']}/mesh")
    assert payload[:4] == b"PPM1" and int(np.frombuffer(payload[8:12], "<u4")[0]) == job["figures"]["faces"]


def test_a_newer_request_supersedes_a_queued_one(served) -> None:
    explorer, port, _ = served
    _first_job(port)
    spec = json.loads(_call(port, "GET", "/api/state")[1])["spectrum"]
    ids = [json.loads(_call(port, "POST", "/api/mesh", {"alpha": repr(spec["median"] * f), "solid": True})[1])["id"] for f in (1.0, 1.5, 2.0)]
    last = _wait_job(port, ids[-1])
    states = [json.loads(_call(port, "GET", f"/api/job/{i}")[1])["state"] for i in ids]
    assert last["state"] == "done" and states[1] in ("superseded", "done") and states.count("superseded") >= 1


@pytest.fixture
def slow_checks(tmp_path: Path, monkeypatch):
    """PyMeshLab's checks take a minute while the returned flag file exists (a crust's self-intersection test takes
    half a minute at 50k points); patched before the engine forks, so its children inherit it."""
    from printprep import backend

    flag = tmp_path / "slow"
    checks = backend._checks

    def slow(*args: object) -> object:
        if flag.exists():
            time.sleep(60)
        return checks(*args)

    monkeypatch.setattr(backend, "_checks", slow)
    return flag


def test_a_move_does_not_wait_for_the_last_meshes_checks(slow_checks, served) -> None:
    explorer, port, _ = served
    first = _first_job(port)
    assert first["figures"]["pending"] == "" and first["figures"]["printable"] is True
    spec = json.loads(_call(port, "GET", "/api/state")[1])["spectrum"]
    slow_checks.touch()
    crust = json.loads(_call(port, "POST", "/api/mesh", {"alpha": "median", "solid": False})[1])["id"]
    for _ in range(600):  # its figures are shown before its checks end, and say so
        job = json.loads(_call(port, "GET", f"/api/job/{crust}")[1])
        if job["figures"]:
            break
        time.sleep(0.05)
    assert job["state"] == "running" and "checking" in job["figures"]["pending"] and job["figures"]["printable"] is not True
    assert job["figures"]["faces"] > 0
    slow_checks.unlink()
    start = time.time()
    moved = json.loads(_call(port, "POST", "/api/mesh", {"alpha": repr(spec["median"] * 2), "solid": True})[1])["id"]
    done = _wait_job(port, moved, timeout=40)  # well before the crust's checks would have ended
    assert done["state"] == "done" and done["figures"]["pending"] == "" and time.time() - start < 40
    left = _wait_job(port, crust, timeout=5)
    assert left["state"] == "done" and "not checked" in left["figures"]["pending"] and left["figures"]["printable"] is not True
    # asked for again, the crust is meshed and checked again, not served with its unchecked figures
    again = json.loads(_call(port, "POST", "/api/mesh", {"alpha": "median", "solid": False})[1])["id"]
    assert again != crust
    checked = _wait_job(port, again)
    assert checked["figures"]["pending"] == "" and isinstance(checked["figures"]["printable"], bool)
    assert checked["figures"]["faces"] == left["figures"]["faces"]


def test_the_server_refuses_what_it_must(served) -> None:
    explorer, port, tmp = served
    job = _first_job(port)
    before = sorted(p.name for p in tmp.iterdir())
    # another host name (DNS rebinding), another page's origin, a form post
    assert _call(port, "GET", "/api/state", headers={"Host": "evil.example:80"})[0] == 403
    assert _call(port, "POST", "/api/export", {"job": job["id"]}, headers={"Origin": "http://evil.example"})[0] == 403
    assert _call(port, "POST", "/api/export", b"job=1", headers={"Content-Type": "application/x-www-form-urlencoded"})[0] == 415
    # no path from the page is trusted
    for name in ("../outside.stl", "/tmp/abs.stl", "sub/x.stl", "x.exe", "..", "a\\b.stl"):
        status, body = _call(port, "POST", "/api/export", {"job": job["id"], "name": name})
        assert status == 400 and json.loads(body)["error"], name
    assert not (tmp.parent / "outside.stl").exists()
    assert _call(port, "GET", "/static/../explorer.py")[0] == 404
    assert _call(port, "GET", "/static/explorer.py")[0] == 404
    assert _call(port, "POST", "/api/mesh", {"alpha": "banana"})[0] == 400
    status, body = _call(port, "POST", "/api/mesh", {"alpha": "1e9"})
    job2 = _wait_job(port, json.loads(body)["id"])
    assert job2["state"] == "failed" and "outside the spectrum" in job2["message"]
    assert sorted(p.name for p in tmp.iterdir()) == before  # nothing written, the input untouched


def test_no_traceback_reaches_the_page(served, monkeypatch) -> None:
    explorer, port, _ = served
    _first_job(port)

    def broken() -> dict:
        raise RuntimeError("secret internals")

    monkeypatch.setattr(explorer, "state", broken)
    status, body = _call(port, "GET", "/api/state")
    assert status == 500 and b"Traceback" not in body and b"secret" not in body and json.loads(body)["error"]


def test_a_mesh_is_shown_as_it_is(tmp_path: Path) -> None:
    from conftest import MESHES

    source = tmp_path / "block.stl"
    shutil.copy(MESHES / "admesh_block_fill-holes-bad.stl", source)
    explorer = Explorer(source, tmp_path / "out.stl")
    server = make_server(explorer)
    explorer.start()
    threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True).start()
    port = server.server_address[1]
    try:
        for _ in range(600):
            state = json.loads(_call(port, "GET", "/api/state")[1])
            if state["ready"]:
                break
            time.sleep(0.1)
        assert state["kind"] == "mesh" and state["mesh"]["state"] == "done"
        figures = state["mesh"]["figures"]
        assert figures["watertight"] is False and "boundary_edges" in figures["failed"]  # its holes, as validate says
        status, payload = _call(port, "GET", "/api/job/0/mesh")
        assert status == 200 and payload[:4] == b"PPM1"
        status, body = _call(port, "POST", "/api/export", {"job": 0})
        assert status == 400 and "nothing to write" in json.loads(body)["error"]
        assert _call(port, "GET", "/api/points")[0] == 404
        assert sorted(p.name for p in tmp_path.iterdir()) == ["block.stl"]
    finally:
        server.shutdown()
        server.server_close()
        explorer.close()


def test_the_command_serves_until_ctrl_c_and_stops_cleanly(tmp_path: Path) -> None:
    import re
    import signal
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "printprep", "view", str(EXAMPLE), "-o", str(tmp_path / "k.stl")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        port = int(re.search(r"http://127\.0\.0\.1:(\d+)/", line).group(1))
        status, page = _call(port, "GET", "/")
        assert status == 200 and b"viewer.min.js" in page
        job = _first_job(port)
        assert job["state"] == "done"
        engine = [p for p in _children(proc.pid)]
        assert engine, "the engine process runs beside the server"
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 0 and "stopped" in err and "Traceback" not in err
    time.sleep(0.5)
    assert not [p for p in engine if Path(f"/proc/{p}").exists() and "zombie" not in Path(f"/proc/{p}/status").read_text().lower()]
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # nothing written without Write


def _children(pid: int) -> list[int]:
    found = []
    for status in Path("/proc").glob("[0-9]*/status"):
        try:
            text = status.read_text()
        except OSError:
            continue
        if f"\nPPid:\t{pid}\n" in text:
            found.append(int(status.parent.name))
    return found


def test_view_refuses_bad_options_in_one_line(runner, tmp_path: Path) -> None:
    res = invoke(runner, "view", tmp_path / "missing.xyz")
    assert res.exit_code == 4 and "no such file" in res.output
    res = invoke(runner, "view", EXAMPLE, "-o", tmp_path / "x.docx")
    assert res.exit_code == 4 and "output format" in res.output
    busy = make_server(Explorer(EXAMPLE, tmp_path / "k.stl"))
    try:
        res = invoke(runner, "view", EXAMPLE, "-o", tmp_path / "k.stl", "--port", str(busy.server_address[1]))
        assert res.exit_code == 4 and "cannot listen" in res.output
    finally:
        busy.server_close()


def test_the_payload_keeps_a_part_far_from_the_origin() -> None:
    from printprep.mesh import Mesh

    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float) * 0.01 + 1e5
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    data = mesh_payload(Mesh(v, f), {"overhang": np.array([0, 255, 0, 255], np.uint8)})
    xyz = np.frombuffer(data[16:16 + 48], "<f4").reshape(-1, 3)
    assert np.allclose(xyz - xyz.min(axis=0), v - v.min(axis=0), atol=1e-6)  # float32 of centred coordinates
    with pytest.raises(ValueError):
        mesh_payload(Mesh(v, f), {"overhang": np.zeros(3)})


# ---------------------------------------------------------------- in a real browser

needs_browser = pytest.mark.skipif(CHROMIUM is None or DRIVER is None, reason="Debian's chromium and chromium-driver are not installed (scripts/install-browser)")


@pytest.fixture
def browser():
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run",
                 "--disable-quic", "--window-size=1280,800"):
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(DRIVER), options=options)
    driver.set_script_timeout(120)
    try:
        yield driver
    finally:
        driver.quit()


def _drawn_pixels(driver, element) -> int:
    """Pixels of a screenshot of the canvas that are not its background colour (its corner's)."""
    import io

    import matplotlib.pyplot as plt

    img = plt.imread(io.BytesIO(element.screenshot_as_png))[..., :3]
    background = img[0, 0]
    return int((np.abs(img - background).sum(axis=2) > 0.05).sum())


def spectrum_top(port: int) -> float:
    return json.loads(_call(port, "GET", "/api/state")[1])["spectrum"]["max"]


def _wait(driver, script: str, *args: object, timeout: float = 120) -> object:
    end = time.time() + timeout
    while time.time() < end:
        value = driver.execute_script(script, *args)
        if value:
            return value
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for: {script}; page errors: {driver.execute_script('return window.printprepPage && window.printprepPage.errors')}")


@needs_browser
def test_the_page_draws_remeshes_and_writes_what_the_command_line_writes(served, browser, runner) -> None:
    explorer, port, tmp = served
    browser.get(f"http://127.0.0.1:{port}/")
    _wait(browser, "return window.printprepPage && window.printprepPage.shownJob !== null")
    canvas = browser.find_element("css selector", "#view canvas")
    assert _drawn_pixels(browser, canvas) > 2000  # the part is drawn
    first = browser.find_element("id", "f-faces").text
    first_command = browser.find_element("id", "command").text
    rungs = _wait(browser, "var b = document.querySelectorAll('#marks button.rung'); return b.length >= 2 ? b.length : 0")
    button = browser.find_elements("css selector", "#marks button.rung")[int(rungs) - 1]
    alpha = button.get_attribute("data-alpha")
    before = _drawn_pixels(browser, canvas)
    button.click()  # a real click on the slider's mark for the ladder's top rung
    _wait(browser, "var p = window.printprepPage; return p.wantedJob !== null && p.shownJob === p.wantedJob && "
                   f"document.getElementById('f-alpha').textContent.startsWith('{alpha}')")
    faces = int(browser.find_element("id", "f-faces").text.replace(",", ""))
    command = browser.find_element("id", "command").text
    # (the kitten's surface at its top rung is auto's, face for face: both carve its pockets; the count changes below)
    assert f"--alpha {alpha}" in command and f"--alpha {alpha}" not in first_command
    cli_file, cli_out = _cli_mesh(runner, command, tmp)
    cli_bytes = cli_file.read_bytes()  # (the next command writes the same file)
    assert faces == _faces_line(cli_out)
    # the slider itself, moved with the keyboard to the spectrum's top: the page meshes what it then shows
    from selenium.webdriver.common.keys import Keys

    browser.find_element("id", "slider").send_keys(Keys.END)
    top = _wait(browser, "var p = window.printprepPage, a = document.getElementById('alpha').value; "
                         "return p.wantedJob !== null && p.shownJob === p.wantedJob && "
                         "document.getElementById('f-alpha').textContent.startsWith(a) && a !== arguments[0] ? a : ''", alpha)
    moved = browser.find_element("id", "command").text
    assert f"--alpha {top}" in moved and float(top) == pytest.approx(spectrum_top(port), rel=1e-5)
    _, top_out = _cli_mesh(runner, moved, tmp)
    top_faces = int(browser.find_element("id", "f-faces").text.replace(",", ""))
    assert top_faces == _faces_line(top_out) and top_faces != int(first.replace(",", ""))  # the figures follow the mesh
    assert _drawn_pixels(browser, canvas) != before  # the new mesh is drawn
    browser.find_element("css selector", f"#marks button[data-alpha='{alpha}']").click()  # back to the rung, for the export
    _wait(browser, "var p = window.printprepPage; return p.shownJob === p.wantedJob && "
                   f"document.getElementById('f-alpha').textContent.startsWith('{alpha}')")
    name = browser.find_element("id", "name")
    name.clear()
    name.send_keys("from-page.stl")
    browser.find_element("id", "write").click()
    _wait(browser, "return document.getElementById('wrote').textContent.startsWith('wrote')")
    assert (tmp / "from-page.stl").read_bytes() == cli_bytes


@needs_browser
def test_the_report_shows_the_part_in_3d_offline(runner, tmp_path: Path, browser) -> None:
    res = invoke(runner, "run", EXAMPLE, "--scale", "60", "--profile", "prusa-mk4", "-o", tmp_path)
    assert res.exit_code == 0, res.output
    page = tmp_path / "kitten.report.html"
    html = page.read_text()
    assert "<h2>3D view</h2>" in html and "<script src" not in html
    report = json.loads((tmp_path / "kitten.report.json").read_text())
    assert report["viewer"]["faces"] > 0 and "overhang" in report["viewer"]["layers"]
    browser.get(page.as_uri())  # a file: a report works without any server
    _wait(browser, "return window.printprepReportViewer !== undefined")
    assert browser.execute_script("return performance.getEntriesByType('resource').map(e => e.name)") == []  # nothing fetched
    canvas = browser.find_element("css selector", "#pp3d canvas")
    plain = _drawn_pixels(browser, canvas)
    assert plain > 2000
    image = browser.execute_script("return arguments[0].toDataURL()", canvas)
    browser.find_element("css selector", "input[name=pp3d-layer][value=overhang]").click()
    assert browser.execute_script("return arguments[0].toDataURL()", canvas) != image  # the overhangs coloured


def _cloud_file(tmp_path: Path, n: int = 6_000) -> Path:
    import trimesh

    truth = trimesh.creation.torus(40, 14, major_sections=128, minor_sections=64)
    source = tmp_path / "torus.xyz"
    np.savetxt(source, trimesh.sample.sample_surface(truth, n, seed=4)[0], fmt="%.6f")
    return source


def test_the_helpers_cut_is_the_one_extract_finds(tmp_path: Path) -> None:
    """The minimum cut found by the helper forked while the cloud is analysed is the cut ``extract`` finds
    in-process, tetrahedron for tetrahedron and normal for normal."""
    from printprep.mca.algorithm import find_cut
    from printprep.view.explorer import _prepare

    an, info, ahead = _prepare(_cloud_file(tmp_path), 1.0, None, None, lambda _: None)
    assert info["kind"] == "cloud" and ahead is not None and an.cut_ahead == ahead.result
    mask, normals = ahead.result()
    here = find_cut(an.tri, an.dual)
    assert here is not None and mask.any() and np.array_equal(mask, here[0]) and np.array_equal(normals, here[1])


def test_a_cloud_that_fails_to_analyse_leaves_no_helper(tmp_path: Path, monkeypatch) -> None:
    import multiprocessing as mp

    from printprep.errors import InputError
    from printprep.view import explorer as ex

    def failing(an: object) -> None:
        raise InputError("the spectrum failed")

    monkeypatch.setattr(ex, "_marks", failing)
    with pytest.raises(InputError):
        ex._prepare(_cloud_file(tmp_path), 1.0, None, None, lambda _: None)
    assert not [p for p in mp.active_children() if p.name == "printprep-view-cut"]
