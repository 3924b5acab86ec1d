"""One clip as one isolated task: keyed by its content and the configuration, so a rerun can skip it.

A task never raises: every failure comes back as ``{"status": "failed", "stage", "error"}`` for the ledger.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
import traceback
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from topview import __version__

#: why a clip was not run again
SKIPPED_REASON = "outputs present for the same input and configuration"
#: manifest sections that change a clip's outputs (cameras: only the clip's own entry)
CONFIG_SECTIONS = ("detector", "tracker", "models", "outputs", "analytics", "geometry")


def file_sha256(path: Path | str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def config_sha256(manifest, camera_id: str | None, options: dict) -> str:
    """What the outputs depend on besides the clip: settings, the camera's entry, options, topview's version."""
    data = manifest.model_dump(mode="json")
    camera = manifest.camera_table().get(camera_id) if camera_id else None
    key = {"version": __version__, **{k: data.get(k) for k in CONFIG_SECTIONS},
           "camera": camera.model_dump(mode="json") if camera is not None else None, "options": options}
    return hashlib.sha256(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()


@lru_cache(maxsize=4)
def _manifest(path: str):
    from topview.io.manifest import load_manifest

    return load_manifest(path, skip_bad_cameras=True)  # as the command that started the night read it


def completed(out_dir: Path, input_key: str, config_key: str) -> bool:
    """A clip is done when its ``run.json`` (written last, atomically) carries the same keys."""
    try:
        meta = json.loads((out_dir / "run.json").read_text())
    except (OSError, json.JSONDecodeError):
        return False
    return meta.get("input_sha256") == input_key and meta.get("config_sha256") == config_key


@dataclass(frozen=True)
class ClipKeys:
    """What decides whether a clip is done: its camera, input and configuration keys, and its output folder."""

    camera_id: str | None
    input_sha256: str
    config_sha256: str
    out_dir: Path

    @property
    def done(self) -> bool:
        return completed(self.out_dir, self.input_sha256, self.config_sha256)


def clip_keys(manifest, clip: str | Path, out_root: str | Path, options: dict) -> ClipKeys:
    from topview.pipeline import clip_output_dir
    from topview.types import ClipInfo

    camera_id = manifest.clip_camera_id(clip)
    out_dir = clip_output_dir(Path(out_root), ClipInfo(Path(clip), camera_id, 0, 0, 0, 0), manifest.clip_day(clip))
    return ClipKeys(camera_id, file_sha256(clip), config_sha256(manifest, camera_id, options), out_dir)


def _stage_of(err: BaseException) -> str:
    from topview.io.models import ModelNotFoundError
    from topview.io.video import ClipError

    if isinstance(err, ClipError):
        return "read"
    if isinstance(err, ModelNotFoundError):
        return "detect"
    frames = [f.name for f in traceback.extract_tb(err.__traceback__)]
    for stage, names in (("geometry", ("geometry_stage", "calibrate_clip", "build_observations")),
                         ("write", ("write_recording", "write_tracks_parquet", "write_tracks_mot")),
                         ("detect+track", ("detect_and_track",))):
        if any(n in frames for n in names):
            return stage
    return "pipeline"


def process_clip(clip: str, manifest_path: str, out_root: str, options: dict) -> dict:
    """Run one clip unless its outputs are already there for the same input and configuration."""
    from topview.pipeline import run_clip

    t0 = time.perf_counter()
    entry = {"clip": clip, "pid": os.getpid()}
    try:
        manifest = _manifest(manifest_path)
        keys = clip_keys(manifest, clip, out_root, options)
        input_key, config_key, out_dir = keys.input_sha256, keys.config_sha256, keys.out_dir
        entry |= {"camera_id": keys.camera_id, "input_sha256": input_key, "config_sha256": config_key,
                  "out_dir": str(out_dir)}
        if keys.done:
            return entry | {"status": "skipped", "reason": SKIPPED_REASON}
        (out_dir / "run.json").unlink(missing_ok=True)  # invalidate first: a kill now leaves it "not done"
        for stale in ("calibration.json", "recording.rrd"):
            (out_dir / stale).unlink(missing_ok=True)
        result = run_clip(clip, manifest, out_root=out_root, max_frames=options.get("max_frames"),
                          write_rerun=options.get("rerun"), log_frames=options.get("log_frames"),
                          run_keys={"input_sha256": input_key, "config_sha256": config_key},
                          blur_people=bool(options.get("blur_people")))
        return entry | {"status": "done", "frames": result.times.frames, "tracks": int(result.tracks["track_id"].nunique())
                        if len(result.tracks) else 0, "warnings": result.warnings,
                        "times": result.times.as_dict(), "seconds": time.perf_counter() - t0}
    except Exception as err:  # noqa: BLE001 - a task reports, never raises: the night goes on
        return entry | {"status": "failed", "stage": _stage_of(err), "error": f"{type(err).__name__}: {err}",
                        "seconds": time.perf_counter() - t0}
