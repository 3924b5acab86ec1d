"""Archive ingest: fetch each camera's current JamCam clip and TfL's camera metadata into the archive layout.

``ARCHIVE/<date>/<camera id>/<YYYY-MM-DD_HH-MM-SS.ffffff>_<camera id>.mp4`` (the capture time from the server's
``Last-Modified``, else the fetch time, UTC), a ``.json`` beside each clip (URL, sha256, size, ETag, times), and
``ARCHIVE/<date>/jamcams.json`` (the metadata as fetched). Every download has a timeout, is retried with backoff on
network errors and 5xx answers, and is checked: HTTP 200, the ``Content-Length`` received in full, the MD5 against
an S3-style ``ETag``, an MP4 ``ftyp`` box (a JPEG's start of image) at the start. A clip already archived with the
same sha256 is not written twice. One camera's failure is reported and the others go on. With ``stills``, each
camera's current JamCam image too, into ``ARCHIVE/<date>/<camera id>/stills/`` (its own folder: the nightly run
reads clips, and several stills of one view are calibrated together, ``topview camera STILL --pool ...``).
"""

from __future__ import annotations

import hashlib
import http.client
import json
import logging
import re
import time
import urllib.error
import urllib.request
from dataclasses import dataclass, field
from datetime import datetime, timezone
from email.utils import parsedate_to_datetime
from pathlib import Path

from topview.outputs.atomic import atomic_path

log = logging.getLogger(__name__)
USER_AGENT = "topview-archive/1 (+https://github.com/; TfL open data)"


class FetchError(RuntimeError):
    """A download that failed every try; the message says which URL and why."""


@dataclass
class Fetched:
    body: bytes
    headers: dict
    url: str
    tries: int


@dataclass
class IngestResult:
    fetched: list[dict] = field(default_factory=list)
    unchanged: list[dict] = field(default_factory=list)
    failed: list[dict] = field(default_factory=list)

    @property
    def exit_code(self) -> int:
        return 0 if not self.failed else 1


def _check(body: bytes, headers: dict, url: str, expect: str | None) -> None:
    length = headers.get("content-length")
    if length is not None and int(length) != len(body):
        raise FetchError(f"{url}: received {len(body)} of {length} bytes (connection cut short)")
    etag = (headers.get("etag") or "").strip('"')
    if re.fullmatch(r"[0-9a-f]{32}", etag) and hashlib.md5(body).hexdigest() != etag:
        raise FetchError(f"{url}: MD5 {hashlib.md5(body).hexdigest()} does not match the ETag {etag} (corrupt download)")
    if expect == "mp4" and (len(body) < 12 or body[4:8] != b"ftyp"):
        raise FetchError(f"{url}: not an MP4 file ({len(body)} bytes, no ftyp box)")
    if expect == "jpeg" and body[:3] != b"\xff\xd8\xff":
        raise FetchError(f"{url}: not a JPEG image ({len(body)} bytes, starts {body[:4]!r})")


def fetch(url: str, timeout_s: float = 20.0, retries: int = 3, backoff_s: float = 1.0,
          expect: str | None = None) -> Fetched:
    """GET ``url`` with a timeout, retrying network errors, 5xx answers and failed checks (``expect``: "mp4" or
    "jpeg", the body's format); 4xx fails at once."""
    last = ""
    for attempt in range(retries + 1):
        if attempt:
            time.sleep(backoff_s * 2 ** (attempt - 1))
        try:
            req = urllib.request.Request(url, headers={"User-Agent": USER_AGENT})
            with urllib.request.urlopen(req, timeout=timeout_s) as resp:
                body = resp.read()
                headers = {k.lower(): v for k, v in resp.headers.items()}
            _check(body, headers, url, expect)
            return Fetched(body, headers, url, attempt + 1)
        except urllib.error.HTTPError as err:
            last = f"HTTP {err.code} {err.reason}"
            if 400 <= err.code < 500 and err.code != 429:
                raise FetchError(f"{url}: {last}") from err
        except (urllib.error.URLError, http.client.HTTPException, TimeoutError, ConnectionError, OSError) as err:
            last = f"{type(err).__name__}: {getattr(err, 'reason', err)}"
        except FetchError as err:
            last = str(err).split(": ", 1)[-1]
        log.info("%s: try %d failed (%s)", url, attempt + 1, last)
    raise FetchError(f"{url}: failed after {retries + 1} tries; last: {last}")


def camera_urls(metadata: list[dict]) -> dict[str, dict]:
    """camera id -> {videoUrl, imageUrl, available, commonName, lat, lon} from TfL's Place/Type/JamCam answer."""
    out = {}
    for place in metadata:
        cid = str(place.get("id", "")).replace("JamCams_", "")
        props = {p.get("key"): p.get("value") for p in place.get("additionalProperties", [])}
        out[cid] = {"videoUrl": props.get("videoUrl"), "imageUrl": props.get("imageUrl"),
                    "available": str(props.get("available", "true")).lower() != "false",
                    "name": place.get("commonName", ""), "lat": place.get("lat"), "lon": place.get("lon")}
    return out


def ingest(endpoints, cameras: list[str] | None, archive: Path | str, now: datetime | None = None,
           stills: bool = False) -> IngestResult:
    """Fetch metadata, then each camera's current clip (``cameras`` None: every camera in the metadata) and, with
    ``stills``, its current image."""
    archive = Path(archive)
    now = now or datetime.now(timezone.utc)
    result = IngestResult()
    opts = {"timeout_s": endpoints.timeout_s, "retries": endpoints.retries, "backoff_s": endpoints.backoff_s}
    try:
        meta = fetch(endpoints.metadata_url, **opts)
        metadata = json.loads(meta.body)
        if not isinstance(metadata, list):
            raise FetchError(f"{endpoints.metadata_url}: expected a JSON list of cameras, got {type(metadata).__name__}")
    except (FetchError, json.JSONDecodeError) as err:
        log.warning("camera metadata unavailable (%s); using the video URL template", err)
        metadata = []
        result.failed.append({"camera_id": "(metadata)", "url": endpoints.metadata_url, "error": str(err)})
    else:
        with atomic_path(archive / f"{now:%Y-%m-%d}" / "jamcams.json") as tmp:
            tmp.write_bytes(meta.body)
    known = camera_urls(metadata)
    # (kind, the metadata's URL key, the URL template without one, the body's format, file suffix, subfolder)
    kinds = [("clip", "videoUrl", endpoints.video_url, "mp4", ".mp4", "")]
    if stills:
        kinds.append(("still", "imageUrl", endpoints.image_url, "jpeg", ".jpg", "stills"))
    for cid in (cameras if cameras else sorted(known)):
        info = known.get(cid, {})
        for kind, key, template, expect, suffix, subfolder in kinds:
            record = {"camera_id": cid, "kind": kind, "url": info.get(key) or template.format(camera_id=cid)}
            if info and not info.get("available", True):
                result.failed.append(record | {"error": "TfL marks this camera unavailable"})
                continue
            try:
                got = fetch(record["url"], expect=expect, **opts)
            except FetchError as err:
                result.failed.append(record | {"error": str(err)})
                continue
            _keep(got, record, archive, subfolder, suffix, info, now, result)
    return result


def _keep(got: Fetched, record: dict, archive: Path, subfolder: str, suffix: str, info: dict, now: datetime,
          result: IngestResult) -> None:
    """Write one fetched file (and its ``.json``) under its capture date, unless the same bytes are there already."""
    cid = record["camera_id"]
    captured = now
    if got.headers.get("last-modified"):
        try:
            captured = parsedate_to_datetime(got.headers["last-modified"]).astimezone(timezone.utc)
        except (TypeError, ValueError):
            pass
    sha = hashlib.sha256(got.body).hexdigest()
    folder = archive / f"{captured:%Y-%m-%d}" / cid / subfolder
    existing = [json.loads(p.read_text()).get("sha256") for p in folder.glob("*.json")] if folder.exists() else []
    record |= {"sha256": sha, "bytes": len(got.body), "tries": got.tries, "captured_utc": captured.isoformat()}
    if sha in existing:
        result.unchanged.append(record)
        return
    path = folder / f"{captured:%Y-%m-%d_%H-%M-%S.%f}_{cid}{suffix}"
    with atomic_path(path) as tmp:
        tmp.write_bytes(got.body)
    with atomic_path(path.with_suffix(".json")) as tmp:
        tmp.write_text(json.dumps(record | {"etag": got.headers.get("etag"), "fetched_utc": now.isoformat(),
                                            "name": info.get("name", ""), "lat": info.get("lat"),
                                            "lon": info.get("lon")}, indent=1))
    result.fetched.append(record | {"path": str(path)})
