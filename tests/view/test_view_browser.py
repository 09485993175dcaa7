"""pprt view in a real browser: headless Chromium (Debian's chromium + chromium-driver) through
selenium's WebDriver, on a procedural scene the suite makes itself (pprt-test-mesh), plus the
server's robustness (malformed requests, port in use, SIGINT).

Run by ctest (tests/CMakeLists.txt, entry view_browser) with $PPRT_BIN and $PPRT_TEST_MESH set.
Optional: $PPRT_VIEW_MESH (a mesh to view instead; "embedded" for the embedded scene),
$PPRT_VIEW_LEVEL (last level, default 3), $PPRT_VIEW_WINDOW (browser window, default 900x600),
$PPRT_VIEW_SHOTS (a folder: one screenshot per state,
scripts/view-screenshots.sh), $PPRT_VIEW_LATENCY (a file: the relight latencies measured).
A missing dependency fails the run with what to install; nothing is skipped.
"""

from __future__ import annotations

import base64
import io
import json
import os
import re
import shutil
import signal
import socket
import statistics
import subprocess
import threading
import time
import urllib.error
import urllib.request

import pytest

try:
    import numpy as np
    from PIL import Image
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
except ImportError as e:  # a failure, not a skip: scripts/install-deps.sh installs these
    raise RuntimeError(
        f"pprt view browser test: {e.name} is missing (install python3-selenium python3-numpy python3-pil "
        "python3-pytest: scripts/install-deps.sh)"
    ) from e

BIN = os.environ.get("PPRT_BIN", "")
PPRT = os.path.join(BIN, "pprt")
TEST_MESH = os.environ.get("PPRT_TEST_MESH", "")
LEVEL = int(os.environ.get("PPRT_VIEW_LEVEL", "3"))
SHOTS = os.environ.get("PPRT_VIEW_SHOTS", "")
WINDOW = os.environ.get("PPRT_VIEW_WINDOW", "900x600")
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMEDRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"
THREE = "/usr/share/javascript/three/three.min.js"


def require_dependencies():
    missing = []
    if not os.access(PPRT, os.X_OK):
        missing.append(f"the pprt CLI at {PPRT!r} (set $PPRT_BIN)")
    if not os.path.isfile(CHROMIUM):
        missing.append("chromium (apt install chromium)")
    if not os.path.isfile(CHROMEDRIVER):
        missing.append("chromedriver (apt install chromium-driver)")
    if not os.path.isfile(THREE):
        missing.append("three.js (apt install libjs-three)")
    if missing:
        pytest.fail("pprt view browser test: missing " + "; ".join(missing) + " (scripts/install-deps.sh)")


def start_view(tmp, *args, port="0"):
    """Starts `pprt view` and returns (process, url) once it prints its URL."""
    mesh = os.environ.get("PPRT_VIEW_MESH", "")
    if mesh == "embedded":
        mesh_args = []
    elif mesh:
        mesh_args = [mesh]
    else:
        mesh_path = os.path.join(tmp, "mesh.ply")
        if not os.path.exists(mesh_path):
            subprocess.run([TEST_MESH, "bumpy:3", mesh_path], check=True)
        mesh_args = [mesh_path]
    env = dict(os.environ, POCL_MAX_PTHREAD_COUNT=os.environ.get("POCL_MAX_PTHREAD_COUNT", "2"))
    cmd = [PPRT, "view", *mesh_args, "--no-open", "--port", port, "--level", str(LEVEL), *args]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    line = p.stdout.readline()
    m = re.search(r"http://127\.0\.0\.1:\d+/", line)
    if not m:
        p.kill()
        raise AssertionError(f"pprt view printed no URL: {line!r} {p.stderr.read()!r}")
    return p, m.group(0)


def get(url, timeout=30):
    """(status, headers, body) of a GET, 4xx/5xx included."""
    try:
        with urllib.request.urlopen(url, timeout=timeout) as r:
            return r.status, r.headers, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.headers, e.read()


def state(url):
    status, _, body = get(url + "api/state")
    assert status == 200
    return json.loads(body)


def wait_for(predicate, what, timeout=300, every=0.2):
    t0 = time.time()
    while time.time() - t0 < timeout:
        value = predicate()
        if value:
            return value
        time.sleep(every)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    require_dependencies()
    tmp = str(tmp_path_factory.mktemp("view"))
    p, url = start_view(tmp, "--env", "sky", "--env", "constant:0.4,0.5,0.7", "-o", os.path.join(tmp, "T.pprt"))
    yield {"url": url, "process": p, "tmp": tmp}
    if p.poll() is None:
        p.send_signal(signal.SIGINT)
        p.wait(timeout=60)


@pytest.fixture(scope="module")
def browser(server):
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--no-sandbox",
              "--window-size=" + WINDOW.replace("x", ","), "--hide-scrollbars"):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    d = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    d.set_script_timeout(60)
    yield d
    d.quit()


def js(d, script, *args):
    return d.execute_script(script, *args)


def canvas_image(d):
    """The WebGL canvas as an (H, W, 3) float array (preserveDrawingBuffer keeps the last frame)."""
    data = js(d, "return document.getElementById('view').toDataURL('image/png')")
    png = base64.b64decode(data.split(",", 1)[1])
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.float64)


def shot(d, name):
    img = canvas_image(d)
    if SHOTS:
        os.makedirs(SHOTS, exist_ok=True)
        d.save_screenshot(os.path.join(SHOTS, name + ".png"))
    return img


def set_control(d, control_id, value, event):
    """Changes a control as a user does: its value, then the event the page listens to."""
    js(d, "const e = document.getElementById(arguments[0]); if (e.type === 'checkbox') e.checked = arguments[1];"
          " else e.value = arguments[1]; e.dispatchEvent(new Event(arguments[2]));", control_id, value, event)


def shown(d):
    return js(d, "return window.pprtView.shown")


def settle(d, frames_after=2):
    """Waits until the page has drawn frames_after more frames (what is uploaded is on screen)."""
    f0 = js(d, "return window.pprtView.frames")
    js(d, "window.dispatchEvent(new Event('resize'))")
    wait_for(lambda: js(d, "return window.pprtView.frames") >= f0 + 1, "a frame", timeout=30, every=0.05)
    time.sleep(0.1 * frames_after)


def page_errors(d):
    errs = list(js(d, "return window.pprtView.errors"))
    errs += [e["message"] for e in d.get_log("browser") if e["level"] == "SEVERE"]
    return errs


def test_page_refines_relights_and_splits(server, browser):
    d, url = browser, server["url"]
    d.get(url)
    # Level 0 explicitly (the bake may be further on by the time the page loads).
    wait_for(lambda: js(d, "return !!document.querySelector('#level option[value=\"0\"]')"), "level 0 to be published")
    set_control(d, "level", "0", "change")
    wait_for(lambda: (shown(d) or {}).get("level") == 0, "level 0 on screen")
    settle(d)
    coarse = shot(d, "level0")
    # Not blank: the mesh covers a good part of the canvas with varied colours.
    background = np.array([0x20, 0x20, 0x20], dtype=np.float64)
    covered = np.abs(coarse - background).sum(axis=2) > 30
    assert covered.mean() > 0.05, f"canvas nearly blank: {covered.mean():.3f} of it drawn"
    assert coarse[covered].std() > 10, "canvas is one flat colour"

    # A second tab while the first is open, then the first closed: the bake goes on.
    first = d.current_window_handle
    d.switch_to.new_window("tab")
    d.get(url)
    wait_for(lambda: (shown(d) or {}).get("level", -1) >= 0, "the second tab to draw a level")
    second = d.current_window_handle
    d.switch_to.window(first)
    d.close()
    d.switch_to.window(second)
    st = wait_for(lambda: (lambda s: s if not s["bake"]["running"] else None)(state(url)), "the bake to finish")
    assert not st["bake"]["error"], st["bake"]["error"]
    assert [l["level"] for l in st["levels"]] == list(range(LEVEL + 1)), "a level is missing after a tab was closed"
    # The page follows the newest level by itself.
    wait_for(lambda: (shown(d) or {}).get("level") == LEVEL, f"level {LEVEL} on screen")
    settle(d)
    status = js(d, "return document.getElementById('status').textContent")
    assert f"level {LEVEL}" in status and "directions" in status and "rays traced" in status, status
    fine = shot(d, f"level{LEVEL}")
    # Shadows sharpen and the light's cells shrink: the finer level differs from level 0 on the mesh.
    diff = np.abs(fine - coarse).sum(axis=2)
    assert (diff[covered] > 12).mean() > 0.02, "level 0 and the last level look the same"

    # Turning the light relights without a bake (and turns the background).
    set_control(d, "rotate", "90", "input")
    wait_for(lambda: (shown(d) or {}).get("rotate") == 90, "the rotated colours")
    settle(d)
    turned = shot(d, "rotated")
    assert (np.abs(turned - fine).sum(axis=2)[covered] > 12).mean() > 0.05, "rotating the light changed nothing"

    # Split view: left the last level, right level 0, under the same light (the sun in front).
    set_control(d, "rotate", "300", "input")
    wait_for(lambda: (shown(d) or {}).get("rotate") == 300, "the colours at 300 degrees")
    settle(d)
    turned = canvas_image(d)
    set_control(d, "splitLevel", "0", "change")
    set_control(d, "split", True, "change")
    wait_for(lambda: (shown(d) or {}).get("split") == 0, "the split view")
    settle(d)
    split = shot(d, "split")
    h, w, _ = split.shape
    left = np.abs(split[:, : w // 2 - 2] - turned[:, : w // 2 - 2]).sum(axis=2).mean()
    right = np.abs(split[:, w // 2 + 2:] - turned[:, w // 2 + 2:]).sum(axis=2).mean()
    assert left < 1.0, f"split view's left half is not the last level ({left:.2f})"
    assert right > 2 * left + 1.0, f"split view's right half is not level 0 ({right:.2f})"
    set_control(d, "split", False, "change")

    assert page_errors(d) == []


def frame_ms(d, draw=True, frames=40):
    """Median interval between animation frames, each drawing the scene (draw) or nothing: what one
    frame costs this browser, as it draws them back to back."""
    return d.execute_async_script("""
      const done = arguments[arguments.length - 1], draw = arguments[0], n = arguments[1], t = [];
      function f(now) {
        t.push(now);
        if (draw) window.dispatchEvent(new Event('resize'));
        if (t.length < n) requestAnimationFrame(f);
        else {
          const dt = t.slice(1).map((x, i) => x - t[i]).sort((a, b) => a - b);
          done(dt[Math.floor(dt.length / 2)]);
        }
      }
      requestAnimationFrame(f);""", draw, frames)


def test_relight_latency(server, browser):
    """>= 20 rotations, each timed from its input event to the frame after its colours arrived."""
    d, url = browser, server["url"]
    d.get(url)
    wait_for(lambda: not state(url)["bake"]["running"], "the bake to finish")
    wait_for(lambda: (shown(d) or {}).get("level") == LEVEL, f"level {LEVEL} on screen")
    settle(d)
    st = state(url)
    js(d, "window.pprtView.latencies = []; window.pprtView.serverMs = []; window.pprtView.breakdown = [];")
    for k in range(24):
        angle = 5 + 7 * k
        set_control(d, "rotate", str(angle), "input")
        wait_for(lambda: js(d, "return window.pprtView.latencies.length") >= k + 1, "a relight", timeout=30,
                 every=0.01)
    lat = js(d, "return window.pprtView.latencies")
    srv = js(d, "return window.pprtView.serverMs")
    parts = js(d, "return window.pprtView.breakdown")
    assert len(lat) >= 20 and all(x > 0 for x in lat)
    assert all(p["fetch"] <= p["draw"] <= p["rasterised"] <= p["total"] for p in parts), parts
    # What one frame costs here, drawn back to back: as shown, without the environment behind the
    # mesh, and drawing nothing.
    full = frame_ms(d)
    set_control(d, "background", "off", "change")
    no_background = frame_ms(d)
    set_control(d, "background", "background", "change")
    idle = frame_ms(d, draw=False)
    med = statistics.median
    report = (f"relight latency, median of {len(lat)} rotations: input to screen {med(lat):.1f} ms "
              f"(min {min(lat):.1f}, max {max(lat):.1f}); of it: input to colours received "
              f"{med([p['fetch'] for p in parts]):.1f} ms, of which the server's relight {med(srv):.1f} ms; "
              f"to the start of the frame drawing them {med([p['draw'] for p in parts]):.1f} ms; "
              f"to the GPU having drawn them {med([p['rasterised'] for p in parts]):.1f} ms. "
              f"Frames drawn back to back: {full:.1f} ms each ({no_background:.1f} without the environment "
              f"behind the mesh; {idle:.1f} drawing nothing)")
    print(report)
    if os.environ.get("PPRT_VIEW_LATENCY"):
        with open(os.environ["PPRT_VIEW_LATENCY"], "a") as f:
            f.write(report + f"; level {LEVEL}, {st['vertices']} vertices, window {WINDOW}\n")
    assert page_errors(d) == []


def test_malformed_requests_get_4xx(server):
    url = server["url"]
    bad = [
        "api/radiance",
        "api/radiance?level=0&env=0",
        "api/radiance?level=x&env=0&rotate=0",
        "api/radiance?level=8&env=0&rotate=0",
        "api/radiance?level=-1&env=0&rotate=0",
        "api/radiance?level=0&env=2&rotate=0",
        "api/radiance?level=0&env=0&rotate=nan",
        "api/radiance?level=0&env=0&rotate=1e400",
        "api/radiance?level=0&env=0&rotate=",
        "api/radiance?level=0&env=0&rotate=0&rotate=1",
        "api/radiance?level=0&env=0&rotate=0&extra=1",
        "api/radiance?level=99999999999999999999&env=0&rotate=0",
        "api/envmap",
        "api/envmap?env=-1",
        "api/state?x=1",
        "api/nothing",
        "../../etc/passwd",
    ]
    for path in bad:
        status, headers, body = get(url + path)
        assert 400 <= status < 500, f"{path}: {status}"
        assert "error" in json.loads(body), f"{path}: no JSON error"
    # Raw garbage on the socket: answered or closed, never a crash.
    port = int(url.rsplit(":", 1)[1].strip("/"))
    for junk in (b"GARBAGE\r\n\r\n", b"GET /api/state HTTP/1.1\r\nContent-Length: -5\r\n\r\n", b"\x00\xff" * 500):
        with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
            s.sendall(junk)
            try:
                s.recv(4096)
            except (socket.timeout, ConnectionResetError):
                pass
    assert server["process"].poll() is None, "the server died"
    assert get(url + "api/state")[0] == 200


def test_concurrent_clients_agree(server):
    url = server["url"]
    wait_for(lambda: not state(url)["bake"]["running"], "the bake to finish")
    results, errors = {}, []

    def client(k):
        try:
            for i in range(15):
                status, _, body = get(url + f"api/radiance?level={LEVEL}&env={i % 2}&rotate={10 * (i % 3)}")
                assert status == 200
                results.setdefault((i % 2, i % 3), set()).add(body)
        except Exception as e:  # noqa: BLE001 (reported below)
            errors.append(repr(e))

    threads = [threading.Thread(target=client, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert all(len(bodies) == 1 for bodies in results.values()), "clients got different colours for one light"


def read_radiance_ply(path):
    data = open(path, "rb").read()
    head, rest = data.split(b"end_header\n", 1)
    n = int(re.search(rb"element vertex (\d+)", head).group(1))
    return np.frombuffer(rest[: 36 * n], dtype="<f4").reshape(n, 9)[:, 3:6]


def test_server_relight_matches_the_cli(server):
    """The server's turned light against `pprt relight --env-rotate` (which re-projects the map)."""
    url, tmp = server["url"], server["tmp"]
    wait_for(lambda: not state(url)["bake"]["running"], "the bake to finish")
    for angle, tolerance in ((0, 1e-4), (90, 1e-4), (30, 0.03)):
        ply = os.path.join(tmp, f"ref_{angle}.ply")
        subprocess.run([PPRT, "relight", os.path.join(tmp, f"T.L{LEVEL}.pprt"), "--env", "sky", "--env-rotate",
                        str(angle), "-o", ply, "-q"], check=True)
        ref = read_radiance_ply(ply)
        status, _, body = get(url + f"api/radiance?level={LEVEL}&env=0&rotate={angle}")
        assert status == 200
        got = np.frombuffer(body, dtype="<f4").reshape(-1, 3)
        rel = np.abs(got - ref).mean() / ref.mean()
        assert rel < tolerance, f"rotate {angle}: mean relative difference {rel:.2e}"


def test_port_in_use_is_a_clear_error(tmp_path):
    require_dependencies()
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        mesh = os.path.join(str(tmp_path), "mesh.ply")
        subprocess.run([TEST_MESH, "bumpy:2", mesh], check=True)
        r = subprocess.run([PPRT, "view", mesh, "--no-open", "--port", str(port), "--level", "0"],
                           capture_output=True, text=True, timeout=120)
    assert r.returncode != 0
    assert f"127.0.0.1:{port}" in r.stderr and "in use" in r.stderr, r.stderr


def test_sigint_stops_cleanly_and_leaves_level_files(tmp_path):
    require_dependencies()
    tmp = str(tmp_path)
    out = os.path.join(tmp, "T.pprt")
    p, url = start_view(tmp, "-o", out)
    wait_for(lambda: len(state(url)["levels"]) >= 1, "level 0")
    p.send_signal(signal.SIGINT)
    assert p.wait(timeout=120) == 0, p.stderr.read()
    levels = [r for r in range(LEVEL + 1) if os.path.exists(os.path.join(tmp, f"T.L{r}.pprt"))]
    assert levels and levels == list(range(len(levels))), f"level files {levels}"
    for r in levels:  # each one loads and relights
        subprocess.run([PPRT, "relight", os.path.join(tmp, f"T.L{r}.pprt"), "--env", "sky", "-o",
                        os.path.join(tmp, f"r{r}.ply"), "-q"], check=True)
    with pytest.raises(OSError):
        get(url + "api/state", timeout=5)  # nothing listens any more
