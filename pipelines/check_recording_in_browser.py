"""Open a recording in the real Rerun web viewer in headless Chromium; screenshot it and check it is not blank.

    python pipelines/check_recording_in_browser.py RECORDING.rrd [--out screenshot.png] [--wait 25]

Serves the file with ``rerun --web-viewer`` on loopback, loads it with Playwright driving Debian's chromium
(``--no-sandbox``, ``renderer=webgl``: the software WebGPU path crashes here), screenshots it every 2 s until the
camera view shows a decoded video frame or ``--wait`` seconds pass, and prints pixel statistics of the whole page and
of the camera view (where the blueprint puts the video: the upper-left three fifths). Exit code 0 when the views
are drawn and the camera view shows a decoded video frame. (The recordings' blueprint opens paused on the first
frame: while playing, Chromium's software rasteriser here never caught up and the video panel stayed on its loading
indicator.)
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_port(port: int, timeout: float) -> None:
    end = time.time() + timeout
    while time.time() < end:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.2)
    raise TimeoutError(f"nothing listening on 127.0.0.1:{port} after {timeout:.0f} s")


def region_stats(img: np.ndarray) -> dict:
    grey = img[..., :3].astype(float).mean(-1)
    return {"std": float(grey.std()), "mean": float(grey.mean()),
            "distinct_colours": int(len(np.unique(img[..., :3].reshape(-1, 3) // 8, axis=0)))}


def check(rrd: Path, out: Path, wait_s: float = 25.0) -> dict:
    from playwright.sync_api import sync_playwright

    web, grpc = _free_port(), _free_port()
    rerun = [sys.executable, "-m", "rerun"]
    server = subprocess.Popen([*rerun, "--web-viewer", "--web-viewer-port", str(web), "--port", str(grpc),
                               str(rrd)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)  # `python -m rerun` starts the viewer binary as a child
    try:
        _wait_port(web, 30)
        _wait_port(grpc, 30)
        url = (f"http://127.0.0.1:{web}/?renderer=webgl&video_decoder=prefer_software&url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy")
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist", "--autoplay-policy=no-user-gesture-required"])
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            errors: list[str] = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("console", lambda m: errors.append(f"console {m.type}: {m.text}") if m.type in ("error", "warning")
                    else None)
            # offline: refuse anything not on loopback at once (fonts, telemetry, version checks, map tiles)
            page.route("**/*", lambda route: route.continue_() if route.request.url.startswith("http://127.0.0.1")
                       else route.abort())
            page.on("requestfailed", lambda r: errors.append(f"request failed: {r.url[:120]} {r.failure}"))
            page.goto(url, wait_until="commit")  # "load" waits out the fonts it cannot fetch offline
            page.wait_for_selector("canvas", timeout=90_000)
            # poll rather than sleep a fixed time: on a loaded machine the first video frame can take far longer
            result = _poll_screenshots(page, out, wait_s)
            browser.close()
    finally:
        os.killpg(server.pid, signal.SIGTERM)  # the wrapper and the binary it started
        try:
            server.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(server.pid, signal.SIGKILL)
    result["page_errors"] = [e for e in errors if "READ-usage buffer" not in e]
    return result


def screenshot_result(out: Path) -> dict:
    """Pixel statistics of a screenshot: the whole page and the camera view (upper-left three fifths)."""
    import matplotlib.image as mpimg

    img = (mpimg.imread(out)[..., :3] * 255).astype(np.uint8)
    h, w = img.shape[:2]
    camera = img[int(0.08 * h):int(0.7 * h), int(0.02 * w):int(0.58 * w)]
    stats = region_stats(camera)
    # a decoded JamCam frame quantised to 8 levels per channel has thousands of colours; boxes and labels on the
    # viewer's flat background a few hundred
    return {"screenshot": str(out), "page": region_stats(img), "camera_view": stats,
            "views_drawn": stats["std"] > 10 and stats["distinct_colours"] > 50,
            "video_decoded": stats["distinct_colours"] > 1500}


def _poll_screenshots(page, out: Path, wait_s: float, every_s: float = 2.0) -> dict:
    """Screenshot every ``every_s`` until the views are drawn and a video frame is decoded, or ``wait_s`` passes."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    start, result = time.time(), None
    while True:
        time.sleep(every_s)
        left_s = wait_s - (time.time() - start)
        try:
            page.screenshot(path=str(out), timeout=max(left_s, 10.0) * 1000)
        except PlaywrightTimeout:
            # the software renderer on a loaded 2-core machine can hold one frame past Playwright's 30 s default
            # (seen once in CI); try again while there is time
            if time.time() - start < wait_s:
                continue
            if result is None:
                raise
            return result
        result = screenshot_result(out)
        result["waited_s"] = round(time.time() - start, 1)
        if (result["views_drawn"] and result["video_decoded"]) or result["waited_s"] >= wait_s:
            return result


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("recording", type=Path)
    ap.add_argument("--out", type=Path, default=Path("recording_screenshot.png"))
    ap.add_argument("--wait", type=float, default=25.0)
    args = ap.parse_args(argv)
    result = check(args.recording, args.out, args.wait)
    print(json.dumps(result, indent=2))
    return 0 if result["views_drawn"] and result["video_decoded"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
