"""Archive ingest against a fake TfL on 127.0.0.1: retries, checksums, truncation, 404, no duplicates."""

from __future__ import annotations

import hashlib
import http.server
import json
import threading
from email.utils import format_datetime
from datetime import datetime, timezone
from pathlib import Path

import pytest
import yaml

from topview.cli import main
from topview.synth import GeoPose, make_scene, render_clip

CAPTURED = datetime(2026, 6, 3, 14, 5, 7, tzinfo=timezone.utc)


@pytest.fixture(scope="module")
def fake_tfl(tmp_path_factory):
    clip = render_clip(make_scene(12, frames=20), tmp_path_factory.mktemp("src"),
                       GeoPose("90000.00201", "x", 51.5, -0.12, 0.0)).video.read_bytes()
    md5 = hashlib.md5(clip).hexdigest()
    import cv2
    import numpy as np

    still = cv2.imencode(".jpg", np.full((288, 352, 3), 90, np.uint8))[1].tobytes()
    hits: dict[str, int] = {}

    class Handler(http.server.BaseHTTPRequestHandler):
        def log_message(self, *args):
            pass

        def send_clip(self, body: bytes, etag: str, length: int | None = None):
            self.send_response(200)
            self.send_header("Content-Type", "video/mp4")
            self.send_header("Content-Length", str(length or len(body)))
            self.send_header("ETag", f'"{etag}"')
            self.send_header("Last-Modified", format_datetime(CAPTURED, usegmt=True))
            self.end_headers()
            self.wfile.write(body)

        def do_GET(self):
            hits[self.path] = hits.get(self.path, 0) + 1
            base = f"http://127.0.0.1:{self.server.server_port}"
            if self.path == "/Place/Type/JamCam":
                places = [{"id": f"JamCams_{cid}", "commonName": f"Road {cid}", "lat": 51.5, "lon": -0.1,
                           "additionalProperties": [{"key": "videoUrl", "value": f"{base}/jamcams/{cid}.mp4"},
                                                    {"key": "imageUrl", "value": f"{base}/jamcams/{cid}.jpg"},
                                                    {"key": "available", "value": "false" if cid.endswith("6") else "true"}]}
                          for cid in ("00001.00001", "00001.00002", "00001.00003", "00001.00004", "00001.00005",
                                      "00001.00006")]
                body = json.dumps(places).encode()
                self.send_response(200)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)
            elif self.path == "/jamcams/00001.00001.mp4":
                self.send_clip(clip, md5)
            elif self.path == "/jamcams/00001.00002.mp4":  # busy twice, then fine
                if hits[self.path] <= 2:
                    self.send_error(503, "Slow Down")
                else:
                    self.send_clip(clip, md5)
            elif self.path == "/jamcams/00001.00001.jpg":
                self.send_clip(still, hashlib.md5(still).hexdigest())
            elif self.path == "/jamcams/00001.00002.jpg":  # a 200 that is not an image
                self.send_clip(b"<html>camera offline</html>", hashlib.md5(b"<html>camera offline</html>").hexdigest())
            elif self.path == "/jamcams/00001.00003.mp4":  # corrupted in transit: the ETag says otherwise
                self.send_clip(clip[:-100] + b"\0" * 100, md5)
            elif self.path == "/jamcams/00001.00005.mp4":  # the connection drops halfway
                self.send_clip(clip[: len(clip) // 2], md5, length=len(clip))
            else:
                self.send_error(404, "Not Found")

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{server.server_port}", clip, hits, still
    server.shutdown()


def test_archive_fetches_retries_and_checks(fake_tfl, tmp_path, capsys):
    base, clip, hits, _ = fake_tfl
    manifest = tmp_path / "m.yaml"
    manifest.write_text(yaml.safe_dump({"tfl": {"metadata_url": f"{base}/Place/Type/JamCam",
                                                "video_url": f"{base}/jamcams/{{camera_id}}.mp4",
                                                "timeout_s": 1, "retries": 2, "backoff_s": 0.05}}))
    archive = tmp_path / "archive"
    code = main(["archive", "--all", "--out", str(archive), "--manifest", str(manifest)])
    out = capsys.readouterr()
    assert code == 1  # some cameras failed
    summary = json.loads(out.out.strip().splitlines()[-1])
    assert summary == {"fetched": 2, "unchanged": 0, "failed": 4}
    day = archive / "2026-06-03"
    saved = sorted(day.glob("*/*.mp4"))
    assert [p.name for p in saved] == ["2026-06-03_14-05-07.000000_00001.00001.mp4",
                                       "2026-06-03_14-05-07.000000_00001.00002.mp4"]
    assert all(p.read_bytes() == clip for p in saved)
    side = json.loads(saved[1].with_suffix(".json").read_text())
    assert side["sha256"] == hashlib.sha256(clip).hexdigest() and side["tries"] == 3
    assert len(list(archive.glob("*/jamcams.json"))) == 1  # as fetched, under the fetch date
    err = out.err
    assert "00001.00003" in err and "does not match the ETag" in err
    assert "00001.00004" in err and "HTTP 404" in err
    assert "00001.00005" in err and ("cut short" in err or "IncompleteRead" in err)
    assert "00001.00006" in err and "unavailable" in err
    assert hits["/jamcams/00001.00004.mp4"] == 1  # a 404 is not retried
    assert hits["/jamcams/00001.00003.mp4"] == 3  # a failed checksum is
    assert not list(archive.rglob(".*tmp*"))
    # a second fetch of the same clips writes nothing new
    assert main(["archive", "--cameras", "00001.00001", "--out", str(archive), "--manifest", str(manifest)]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["unchanged"] == 1
    assert len(list(day.glob("00001.00001/*.mp4"))) == 1


def test_archived_clips_are_found_by_the_nightly_layout(fake_tfl, tmp_path):
    from datetime import date

    from topview.batch.nightly import clips_for_day
    from topview.io.manifest import parse_manifest

    base, _, _, _ = fake_tfl
    manifest = tmp_path / "m.yaml"
    manifest.write_text(yaml.safe_dump({"tfl": {"metadata_url": f"{base}/Place/Type/JamCam", "retries": 0,
                                                "backoff_s": 0}}))
    archive = tmp_path / "archive"
    main(["archive", "--cameras", "00001.00001", "--out", str(archive), "--manifest", str(manifest)])
    m = parse_manifest({"clips": {"archive_root": str(archive)}})
    found = clips_for_day(m, date(2026, 6, 3))
    assert [Path(p).name for p in found] == ["2026-06-03_14-05-07.000000_00001.00001.mp4"]


def test_archive_keeps_stills_apart_from_the_clips(fake_tfl, tmp_path, capsys):
    from datetime import date

    from topview.batch.nightly import clips_for_day
    from topview.io.manifest import parse_manifest

    base, clip, _, still = fake_tfl
    manifest = tmp_path / "m.yaml"
    manifest.write_text(yaml.safe_dump({"tfl": {"metadata_url": f"{base}/Place/Type/JamCam", "retries": 2,
                                                "backoff_s": 0}}))  # (00001.00002's clip: busy twice at first)
    archive = tmp_path / "archive"
    args = ["archive", "--cameras", "00001.00001", "00001.00002", "--stills", "--out", str(archive), "--manifest",
            str(manifest)]
    assert main(args) == 1  # 00001.00002's image is not one
    out = capsys.readouterr()
    assert json.loads(out.out.strip().splitlines()[-1]) == {"fetched": 3, "unchanged": 0, "failed": 1}
    assert "00001.00002  still" in out.err and "not a JPEG image" in out.err
    day = archive / "2026-06-03"
    kept = sorted(p.relative_to(day).as_posix() for p in day.rglob("*.jpg"))
    assert kept == ["00001.00001/stills/2026-06-03_14-05-07.000000_00001.00001.jpg"]
    assert (day / kept[0]).read_bytes() == still
    side = json.loads((day / kept[0]).with_suffix(".json").read_text())
    assert side["kind"] == "still" and side["sha256"] == hashlib.sha256(still).hexdigest()
    found = clips_for_day(parse_manifest({"clips": {"archive_root": str(archive)}}), date(2026, 6, 3))
    assert [Path(p).name for p in found] == ["2026-06-03_14-05-07.000000_00001.00001.mp4",
                                             "2026-06-03_14-05-07.000000_00001.00002.mp4"]  # no still among them
    main(args)  # again: the same clip and still are not written twice
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["unchanged"] == 3
    assert len(list(day.rglob("*.jpg"))) == 1 and len(list(day.glob("00001.00001/*.mp4"))) == 1
