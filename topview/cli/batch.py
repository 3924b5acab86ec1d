"""`topview run`, `synth`, `nightly` and `archive`: clips in, per-clip outputs and archives out."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from topview.cli.inputs import manifest_and_day, manifest_or_none, unwritable


def cmd_run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from topview.io.models import ModelNotFoundError
    from topview.io.video import ClipError, ClipReader
    from topview.pipeline import run_clip

    manifest = manifest_or_none(args.manifest)
    if manifest is None:
        return 2
    # the same root the day report reads by default
    out_root = args.out if args.out is not None else manifest.resolve(manifest.outputs.root)
    if problem := unwritable(out_root):
        print(f"error: {problem}", file=sys.stderr)
        return 2
    status = 0
    for clip in args.clips:
        try:
            with ClipReader(clip) as reader:
                total = reader.info.frame_count if args.max_frames is None else min(args.max_frames,
                                                                                    reader.info.frame_count)
            # no bar where stderr is no terminal (a cron job's log would get a line of carriage returns per clip)
            bar_off = True if args.quiet else None
            with tqdm(total=total, desc=Path(clip).name[-30:], unit="frame", disable=bar_off) as bar:
                result = run_clip(clip, manifest, out_root=out_root, detector=args.detector, tracker=args.tracker,
                                  max_frames=args.max_frames, write_rerun=not args.no_rerun,
                                  log_frames=False if args.no_frames else None, on_frames=bar.update,
                                  blur_people=args.blur_people)
        except (ClipError, ModelNotFoundError, ValueError, OSError) as err:  # OSError: e.g. the disk filled up
            print(f"error: {err}", file=sys.stderr)
            status = 1
            continue
        n_tracks = result.tracks["track_id"].nunique()
        t = result.times
        print(f"{clip}: {t.frames} frames, {n_tracks} tracks, {len(result.tracks)} observations -> {result.out_dir}"
              f"  [decode {t.decode_s:.1f}s, detect {t.detect_s:.1f}s, track {t.track_s:.1f}s, write {t.write_s:.1f}s]")
    return status


def cmd_synth(args: argparse.Namespace) -> int:
    from topview.synth import synth

    try:
        width, height = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        print(f"error: --size must look like 352x288, got {args.size!r}", file=sys.stderr)
        return 2
    clip = synth(args.out, seed=args.seed, frames=args.frames, size=(width, height), weather=args.weather)
    print(f"{clip.video}\n  ground truth: {clip.truth_json.name}, {clip.objects.name}, {clip.gt_mot.name}")
    print(f"  run it: topview run {clip.video} --detector 'replay:auto?noise=0.03&miss=0.1'")
    return 0


def cmd_nightly(args: argparse.Namespace) -> int:
    from topview.batch.nightly import archive_problem, clips_for_day, models_problem, run_nightly, why_no_clips

    if args.json and not args.dry_run:
        print("error: --json prints the plan of --dry-run; a night's summary is OUT/nightly_<date>.json",
              file=sys.stderr)
        return 2
    manifest, day = manifest_and_day(args)
    if manifest is None:
        return 2
    problem = unwritable(args.out, create=not args.dry_run) or archive_problem(manifest) or models_problem(manifest)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    clips = clips_for_day(manifest, day)
    if not clips:  # a quiet night, or a wrong date or glob: say which
        print(f"warning: {why_no_clips(manifest, day)}", file=sys.stderr)
    options = {"max_frames": args.max_frames, "blur_people": args.blur_people}
    if args.no_frames:
        options["log_frames"] = False
    if args.no_rerun:
        options["rerun"] = False
    if args.dry_run:
        return _print_plan(manifest, clips, day, args, options)

    def progress(entry):
        if not args.quiet:
            extra = entry.get("error") or entry.get("reason") or f"{entry.get('frames', 0)} frames"
            print(f"  {entry['status']:<8} {Path(entry['clip']).name}  {extra}", flush=True)

    result = run_nightly(manifest, day, args.out, engine=args.engine, workers=args.workers,
                         ray_address=args.ray_address, options=options, progress=progress, clips=clips)
    print(f"{day}: {result.done} done, {result.failed} failed, {result.skipped} skipped in {result.seconds:.0f} s"
          + (f"; report: {result.report}" if result.report
             else "; no report (no clip of a camera with a position saw a road user)"))
    for f in result.failures:
        print(f"  failed: {f['clip']} [{f['stage']}] {f['error']}", file=sys.stderr)
    for problem in result.manifest_problems:
        print(f"  manifest: {problem} (entry left out)", file=sys.stderr)
    return result.exit_code


def _print_plan(manifest, clips, day, args, options) -> int:
    """``nightly --dry-run``: per camera, the clips that would run or are done and how they would be mapped."""
    import json

    import pandas as pd

    from topview.batch.nightly import night_options
    from topview.batch.plan import plan_night

    plan = plan_night(manifest, clips, day, args.out, night_options(manifest, options))
    cameras = plan.cameras()
    if args.json:
        print(json.dumps({"day": str(day), "cameras": cameras.to_dict("records"),
                          "clips": plan.clips.astype(object).where(plan.clips.notna(), None).to_dict("records"),
                          "manifest_problems": plan.problems}, indent=2))
        return plan.exit_code
    if len(cameras):
        with pd.option_context("display.max_rows", None, "display.width", 200, "display.max_colwidth", 60):
            print(cameras.to_string(index=False))
    counts = plan.clips["action"].value_counts() if len(plan.clips) else pd.Series(dtype=int)
    on_map = int((~cameras["placement"].str.startswith("off the map")).sum()) if len(cameras) else 0
    print(f"{day}: {len(plan.clips)} clips of {len(cameras)} cameras: {int(counts.get('run', 0))} would run, "
          f"{int(counts.get('done', 0))} done already (skipped); {on_map} of {len(cameras)} cameras on the map")
    for row in plan.clips[plan.clips["action"].isin(["empty file", "unreadable"])].itertuples():
        print(f"  would fail: {row.clip} ({row.action}{': ' + row.error if isinstance(row.error, str) else ''})",
              file=sys.stderr)
    for problem in plan.problems:
        print(f"  manifest: {problem} (entry left out)", file=sys.stderr)
    return plan.exit_code


def cmd_archive(args: argparse.Namespace) -> int:
    import json

    from topview.io.archive import ingest

    manifest = manifest_or_none(args.manifest)
    if manifest is None:
        return 2
    if not args.cameras and not args.all:
        print("error: name cameras with --cameras ID ... or fetch every camera with --all", file=sys.stderr)
        return 2
    if problem := unwritable(args.out):
        print(f"error: {problem}", file=sys.stderr)
        return 2
    result = ingest(manifest.tfl, None if args.all else args.cameras, args.out, stills=args.stills)
    for r in result.fetched:
        print(f"  fetched   {r['camera_id']}  {r['kind']}  {r['bytes']:,} bytes -> {r['path']}")
    for r in result.unchanged:
        print(f"  unchanged {r['camera_id']}  {r['kind']}  (already archived, sha256 {r['sha256'][:12]})")
    for r in result.failed:
        print(f"  failed    {r['camera_id']}  {r.get('kind', '')}  {r['error']}", file=sys.stderr)
    print(json.dumps({"fetched": len(result.fetched), "unchanged": len(result.unchanged),
                      "failed": len(result.failed)}))
    return result.exit_code
