"""``topview nightly``: a day's archived clips -> per-clip outputs -> per-camera GIS -> the city report.

Layout under ``OUT``: ``runs/<camera>/<clip>/`` (what ``topview run`` writes), ``report/<date>/`` (GeoPackages,
map, CSV, HTML), ``ledger/<date>.jsonl`` (every clip's outcome, appended as it happens) and
``nightly_<date>.json`` (the summary). Running the same command again skips clips already done with the same
input bytes and configuration, so a killed night resumes where it stopped.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field
from datetime import date, datetime, timezone
from pathlib import Path

from topview.batch.ledger import Ledger, summarise
from topview.batch.tasks import process_clip
from topview.io.manifest import Manifest
from topview.outputs.atomic import atomic_path

log = logging.getLogger(__name__)


@dataclass
class NightlyResult:
    day: date
    done: int = 0
    failed: int = 0
    skipped: int = 0
    failures: list[dict] = field(default_factory=list)
    report: Path | None = None
    seconds: float = 0.0
    manifest_problems: list[str] = field(default_factory=list)  # camera entries left out of the manifest

    @property
    def exit_code(self) -> int:
        return 0 if self.failed == 0 and not self.manifest_problems else 1


def clips_for_day(manifest: Manifest, day: date) -> list[Path]:
    """The manifest's clips that belong to ``day``: by the start time in the file name, else the archive layout's
    ``{date}`` (``clips.naming``), else a folder named for the day."""
    tag = f"{day:%Y-%m-%d}"
    out = []
    for clip in manifest.clip_paths():
        clip_day = manifest.clip_day(clip)
        if clip_day == day or (clip_day is None and tag in clip.parts):
            out.append(clip)
    return out


def archive_problem(manifest: Manifest) -> str | None:
    """Why the manifest cannot name any clip (no ``clips`` section, a missing archive root), else None."""
    if manifest.clips is None:
        return f"{manifest.source or '<manifest>'}: no clips section (give clips.archive_root with a glob, or files)"
    root = manifest.clips.archive_root
    if root is not None and not manifest.resolve(root).is_dir():
        return f"{manifest.source or '<manifest>'}: clips.archive_root {manifest.resolve(root)} is not a folder"
    return None


def models_problem(manifest: Manifest) -> str | None:
    """Why the night's models cannot be had (the detector's, DeepSORT's embedder), else None. Resolved once here,
    downloads included, so a missing file is one error before the night instead of one failure per clip."""
    from topview.io.models import ModelNotFoundError, resolve_model
    from topview.track import DEEPSORT_EMBEDDER_MODEL

    names = [] if manifest.detector.model.startswith("replay:") else [manifest.detector.model]
    if manifest.tracker.name == "deepsort":
        names.append(DEEPSORT_EMBEDDER_MODEL)
    try:
        for name in names:
            resolve_model(name, models=manifest.models)
    except (ModelNotFoundError, OSError, ValueError) as err:  # OSError: a failed download (requests' errors)
        return str(err)
    return None


def why_no_clips(manifest: Manifest, day: date) -> str:
    """What the archive holds when none of its clips is of ``day``, to tell a wrong date from a wrong glob."""
    clips = manifest.clip_paths()
    where = (f"{manifest.resolve(manifest.clips.archive_root)}/{manifest.clips.glob}"
             if manifest.clips is not None and manifest.clips.archive_root is not None else "the manifest's files")
    if not clips:
        return f"no file matches {where}"
    dated = [d for d in map(manifest.clip_day, clips) if d is not None]
    days, undated = sorted(set(dated)), len(clips) - len(dated)
    seen = (f"day {days[0]}" if len(days) == 1 else f"days {days[0]} .. {days[-1]}") if days else "no dated clips"
    return (f"none of the {len(clips)} clips under {where} is of {day} ({seen}"
            + (f"; {undated} with no date in their name or folder" if undated else "") + ")")


def night_options(manifest: Manifest, options: dict | None = None) -> dict:
    """The options every clip of the night runs with: the manifest's output settings under the command's own.
    They are part of each clip's configuration key, so a plan of the night must use the same."""
    return {"rerun": manifest.outputs.rerun, "log_frames": manifest.outputs.log_frames, **(options or {})}


def run_nightly(manifest: Manifest, day: date, out: Path | str, engine: str = "local", workers: int = 2,
                ray_address: str | None = None, options: dict | None = None, report: bool = True,
                progress=None, clips: list[Path] | None = None) -> NightlyResult:
    """``clips``: the day's clips when the caller has listed them already (default :func:`clips_for_day`)."""
    from topview.batch import engines

    if manifest.source is None:
        raise ValueError("run_nightly needs a manifest loaded from a file (workers re-read it)")
    t0 = time.perf_counter()
    out = Path(out)
    runs = out / "runs"
    options = night_options(manifest, options)
    clips = clips_for_day(manifest, day) if clips is None else clips
    ledger = Ledger(out / "ledger" / f"{day:%Y-%m-%d}.jsonl")
    jobs = [(str(c), str(manifest.source), str(runs), options) for c in clips]
    run_id = datetime.now(timezone.utc).isoformat(timespec="seconds")
    ledger.append({"event": "start", "status": "start", "run": run_id, "day": str(day), "clips": len(jobs),
                   "engine": engine, "workers": workers})
    if engine == "ray":
        results = engines.run_ray(process_clip, jobs, workers, ray_address)
    elif engine == "local" and workers > 1:
        results = engines.run_local(process_clip, jobs, workers)
    elif engine in ("local", "serial"):
        results = engines.run_serial(process_clip, jobs)
    else:
        raise ValueError(f"unknown engine {engine!r}; choose local or ray")
    entries = []
    for entry in results:
        entry = entry | {"run": run_id}
        ledger.append(entry)
        entries.append(entry)
        if entry["status"] == "failed":
            log.warning("%s: failed in %s: %s", Path(entry["clip"]).name, entry.get("stage"), entry.get("error"))
        if progress:
            progress(entry)
    summary = summarise(entries)
    result = NightlyResult(day, summary["done"], summary["failed"], summary["skipped"], summary["failures"],
                           manifest_problems=[problem for _, problem in manifest.camera_problems])
    if report:
        from topview.daily import report_day

        _, files = report_day(manifest, day, out / "report", runs)
        result.report = files.get("report.html")
    result.seconds = time.perf_counter() - t0
    ledger.append({"event": "end", "status": "end", "run": run_id, "done": result.done, "failed": result.failed,
                   "skipped": result.skipped, "seconds": result.seconds})
    with atomic_path(out / f"nightly_{day:%Y-%m-%d}.json") as tmp:
        tmp.write_text(json.dumps({"day": str(day), "engine": engine, "workers": workers, "clips": len(jobs),
                                   "done": result.done, "failed": result.failed, "skipped": result.skipped,
                                   "failures": result.failures, "manifest_problems": result.manifest_problems,
                                   "report": str(result.report or ""),
                                   "seconds": result.seconds}, indent=2))
    return result
