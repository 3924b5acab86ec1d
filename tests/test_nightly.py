"""The nightly runner: failures isolated and reported, resume after SIGKILL equals an uninterrupted run, Ray
equals local, full recordings read back."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import geopandas as gpd
import numpy as np
import pandas as pd
import pytest
import yaml

from topview.cli import main
from topview.synth import GeoPose, make_scene, render_clip

DAY = "2026-06-02"
START = datetime(2026, 6, 2, 7, 0, tzinfo=timezone.utc)
CAMERAS = [GeoPose(f"90000.0010{i}", f"Synthetic {i}", 51.50 + 0.004 * i, -0.13 + 0.006 * i, 40.0 * i) for i in (1, 2, 3)]
FRAMES = 60


@pytest.fixture(scope="module")
def archive(tmp_path_factory):
    """Three good synthetic clips, a corrupt one and an empty one, under <root>/archive/<date>/<camera>/."""
    root = tmp_path_factory.mktemp("night")
    for seed, pose in zip((11, 12, 13), CAMERAS):
        render_clip(make_scene(seed, frames=FRAMES), root / "archive" / DAY / pose.camera_id, pose, START)
    bad = root / "archive" / DAY / "90000.00104"
    bad.mkdir(parents=True)
    (bad / f"{START:%Y-%m-%d_%H-%M-%S}.000000_90000.00104.mp4").write_bytes(os.urandom(5000))
    (bad / f"{START:%Y-%m-%d_%H-%M-%S}.000000_90000.00105.mp4").write_bytes(b"")
    manifest = root / "data_manifest.yaml"
    manifest.write_text(yaml.safe_dump({
        "cameras": [{"id": p.camera_id, "name": p.name, "lat": p.lat, "lon": p.lon, "heading_deg": p.heading_deg}
                    for p in CAMERAS],
        "clips": {"archive_root": "archive", "glob": "**/*.mp4"},
        "detector": {"model": "replay:auto?noise=0.03&miss=0.1&fp=0.3&seed=1"}}))
    return root, manifest


def nightly(manifest: Path, out: Path, *extra: str) -> int:
    return main(["nightly", "--manifest", str(manifest), "--date", DAY, "--out", str(out), "-q", *extra])


@pytest.fixture(scope="module")
def baseline(archive, tmp_path_factory):
    root, manifest = archive
    out = tmp_path_factory.mktemp("baseline")
    code = nightly(manifest, out, "--workers", "2")
    return out, code


def ledger(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "ledger" / f"{DAY}.jsonl").read_text().splitlines()]


def clip_outputs(out: Path) -> dict[str, pd.DataFrame]:
    return {p.parent.name: pd.read_parquet(p) for p in sorted((out / "runs").glob("*/*/tracks.parquet"))}


def test_bad_clips_are_reported_and_the_rest_finish(baseline):
    out, code = baseline
    assert code == 1  # some clips failed
    entries = [e for e in ledger(out) if e["status"] in ("done", "failed", "skipped")]
    done = [e for e in entries if e["status"] == "done"]
    failed = {Path(e["clip"]).name: e for e in entries if e["status"] == "failed"}
    assert len(done) == 3 and len(failed) == 2
    for name, entry in failed.items():
        assert entry["stage"] == "read" and name in entry["error"], entry
    summary = json.loads((out / f"nightly_{DAY}.json").read_text())
    assert (summary["done"], summary["failed"], summary["skipped"]) == (3, 2, 0)
    report = out / "report" / DAY
    assert (report / "report.html").exists() and (report / "london.gpkg").exists()
    cams = gpd.read_file(report / "london.gpkg", layer="cameras")
    assert sorted(cams["camera_id"]) == [p.camera_id for p in CAMERAS]


def test_people_walk_at_their_rendered_speed_under_the_automatic_calibration(archive, baseline):
    """calibration.json's speed_check.walking_mps, the check of a clip's scale along people's paths, is the
    renderer's walking speed (the median of each walker's median) within 15% on every clip with walkers, so
    none is warned of; the cameras layer carries the camera's."""
    root, _ = archive
    out, _ = baseline
    checked = 0
    for pose in CAMERAS:
        clip = next((root / "archive" / DAY / pose.camera_id).glob("*.mp4"))
        objects = pd.read_parquet(clip.with_suffix(".objects.parquet"))
        walking = objects[(objects["class"] == "person") & (objects["speed_mps"] >= 0.5) & (objects["frame"] < FRAMES)]
        truth = walking.groupby("object_id")["speed_mps"].median().median()
        check = json.loads(next((out / "runs" / pose.camera_id).glob("*/calibration.json")).read_text())["speed_check"]
        if check["walkers"] >= 3:
            checked += 1
            assert abs(np.log(check["walking_mps"] / truth)) < np.log(1.15), (pose.camera_id, check, truth)
            assert not check["walking_off"]
    assert checked >= 2
    cams = gpd.read_file(out / "report" / DAY / "london.gpkg", layer="cameras")
    assert cams["walking_mps"].between(0.9, 2.0).sum() >= 1


def test_rerun_skips_everything_done(archive, baseline):
    _, manifest = archive
    out, _ = baseline
    before = {k: v.copy() for k, v in clip_outputs(out).items()}
    assert nightly(manifest, out, "--workers", "2") == 1  # the bad clips fail again
    last_run = [e for e in ledger(out) if e["run"] == ledger(out)[-1]["run"]]
    assert sum(e["status"] == "skipped" for e in last_run) == 3
    after = clip_outputs(out)
    assert before.keys() == after.keys()
    for k in before:
        pd.testing.assert_frame_equal(before[k], after[k])


def test_sigkill_midway_then_resume_equals_an_uninterrupted_run(archive, baseline, tmp_path):
    _, manifest = archive
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "topview", "nightly", "--manifest", str(manifest), "--date", DAY, "--out", str(out),
           "--workers", "1", "-q"]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    path = out / "ledger" / f"{DAY}.jsonl"
    deadline = time.time() + 240
    while time.time() < deadline:  # kill as soon as the first clip is recorded as done
        if path.exists() and '"status": "done"' in path.read_text():
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    first = [e for e in ledger(out) if e["status"] == "done"]
    assert 1 <= len(first) < 3, "the kill must land midway"
    assert nightly(manifest, out, "--workers", "1") == 1
    resumed = [e for e in ledger(out) if e["run"] == ledger(out)[-1]["run"]]
    assert sum(e["status"] == "skipped" for e in resumed) == len(first)
    base, got = clip_outputs(baseline[0]), clip_outputs(out)
    assert base.keys() == got.keys() and len(got) == 3
    for k in base:
        pd.testing.assert_frame_equal(base[k], got[k])
    assert not list(out.rglob(".*.tmp-*")), "no temporary file left behind"
    for layer in ("observations", "proximity_events", "occupancy"):
        a = gpd.read_file(baseline[0] / "report" / DAY / "london.gpkg", layer=layer)
        b = gpd.read_file(out / "report" / DAY / "london.gpkg", layer=layer)
        assert len(a) == len(b), layer


def test_ray_engine_gives_the_local_engines_outputs(archive, baseline, tmp_path):
    pytest.importorskip("ray")
    _, manifest = archive
    assert nightly(manifest, tmp_path / "ray", "--engine", "ray", "--workers", "2") == 1
    base, got = clip_outputs(baseline[0]), clip_outputs(tmp_path / "ray")
    assert base.keys() == got.keys()
    for k in base:
        pd.testing.assert_frame_equal(base[k], got[k])


def test_full_recording_has_every_view(baseline):
    from topview.outputs.rerun_log import read_recording

    out, _ = baseline
    rrd = next((out / "runs").glob("90000.00101/*/recording.rrd"))
    df = read_recording(rrd, index="frame")
    assert sorted(df["frame"]) == list(range(FRAMES))
    cols = set(df.columns)
    for entity in ("/camera/video:AssetVideo:blob", "/camera/video:VideoFrameReference:timestamp",
                   "/camera/boxes:Boxes2D:labels", "/camera/boxes3d:LineStrips2D:strips", "/camera/vp:Points2D:positions",
                   "/camera/horizon:LineStrips2D:strips", "/bev/road_users:Points2D:positions",
                   "/bev/footprints:LineStrips2D:strips", "/bev/trajectories:LineStrips2D:strips",
                   "/map/road_users:GeoPoints:positions", "/map/tracks:GeoLineStrings:line_strings",
                   "/counts/road_users:Scalars:scalars", "/counts/contacts:Scalars:scalars",
                   "/calibration:TextDocument:text"):
        assert entity in cols, entity
    assert {"frame", "time"} <= cols
    # the camera the clip was mapped with, readable beside the views
    calibration = json.loads((rrd.parent / "calibration.json").read_text())
    text = str(np.asarray(df["/calibration:TextDocument:text"].dropna().iloc[0]).ravel()[0])
    assert f"{calibration['focal_px']:.0f} px" in text and f"{calibration['camera_height_m']:.2f} m" in text
    assert ("unstable" in text) is (not calibration["stability"]["stable"]), text
    tracks = pd.read_parquet(rrd.parent / "tracks.parquet")
    row = df.set_index("frame").loc[10]
    n = (tracks["frame"] == 10).sum()
    assert len(row["/camera/boxes:Boxes2D:labels"]) == n
    assert np.asarray(row["/counts/road_users:Scalars:scalars"]).ravel()[0] == n
    latlon = np.stack(row["/map/road_users:GeoPoints:positions"])
    want = tracks.loc[tracks["frame"] == 10, ["lat", "lon"]].dropna().to_numpy()
    assert np.allclose(np.sort(latlon, 0), np.sort(want, 0))


def test_recording_size_is_the_clip_plus_the_vectors(archive, tmp_path):
    root, manifest = archive
    clip = next((root / "archive" / DAY / CAMERAS[0].camera_id).glob("*.mp4"))
    args = ["run", str(clip), "--manifest", str(manifest), "-q"]
    assert main([*args, "--out", str(tmp_path / "with")]) == 0
    assert main([*args, "--out", str(tmp_path / "without"), "--no-frames"]) == 0
    with_video = next((tmp_path / "with").rglob("recording.rrd")).stat().st_size
    vectors = next((tmp_path / "without").rglob("recording.rrd")).stat().st_size
    assert with_video <= 1.5 * clip.stat().st_size + vectors


def test_a_clip_the_viewer_cannot_play_is_recorded_as_an_h264_copy(archive, tmp_path):
    """OpenCV's default MPEG-4 Part 2 ("mp4v") is no codec Rerun's AssetVideo reads: the run warns, logs an H.264
    copy of every frame and keeps all its other outputs (before, the recording stage raised and the clip failed)."""
    import cv2
    import rerun as rr

    from topview.io.video import ClipReader
    from topview.outputs.rerun_log import read_recording, unplayable_video

    root, manifest = archive
    clip = next((root / "archive" / DAY / CAMERAS[0].camera_id).glob("*.mp4"))
    mp4v = tmp_path / clip.name
    with ClipReader(clip) as reader:
        writer = cv2.VideoWriter(str(mp4v), cv2.VideoWriter_fourcc(*"mp4v"), reader.info.fps,
                                 (reader.info.width, reader.info.height))
        for frame in reader.frames():
            writer.write(frame.image_bgr)
        writer.release()
    mp4v.with_suffix(".gt.txt").write_bytes(clip.with_suffix(".gt.txt").read_bytes())  # the replay detector's boxes
    assert unplayable_video(clip) is None
    assert "mp4v" in unplayable_video(mp4v)
    assert main(["run", str(mp4v), "--manifest", str(manifest), "--out", str(tmp_path / "out"), "-q"]) == 0
    run_dir = next((tmp_path / "out").rglob("run.json")).parent
    assert any("cannot play" in w and "mp4v" in w for w in json.loads((run_dir / "run.json").read_text())["warnings"])
    assert not list(run_dir.glob(".h264-*")), "the copy is removed once the recording holds it"
    df = read_recording(run_dir / "recording.rrd", index="frame")
    blob = np.asarray(df["/camera/video:AssetVideo:blob"].dropna().iloc[0]).ravel()
    blob = np.concatenate([np.asarray(b, dtype=np.uint8).ravel() for b in blob]).tobytes()
    times = rr.AssetVideo(contents=blob, media_type="video/mp4").read_frame_timestamps_nanos()
    assert len(times) == FRAMES  # every frame, in a codec the viewer plays
    refs = df["/camera/video:VideoFrameReference:timestamp"].dropna()
    assert len(refs) == FRAMES
    assert len(pd.read_parquet(run_dir / "tracks.parquet")) and (run_dir / "calibration.json").exists()


def test_blurred_copy_hides_people_and_keeps_the_rest(archive, tmp_path):
    from topview.io.video import ClipReader
    from topview.outputs.video import write_h264

    root, _ = archive
    clip = next((root / "archive" / DAY / CAMERAS[0].camera_id).glob("*.mp4"))
    objects = pd.read_parquet(clip.with_suffix(".objects.parquet"))
    people = objects[(objects["class"] == "person") & ((objects["y2"] - objects["y1"]) > 12)]
    assert len(people), "the scene has visible people"
    dst = write_h264(clip, tmp_path / "blurred.mp4", people, max_frames=FRAMES)
    with ClipReader(clip) as a, ClipReader(dst) as b:
        src = [f.image_bgr.astype(float) for f in a.frames(max_frames=FRAMES)]
        out = [f.image_bgr.astype(float) for f in b.frames(max_frames=FRAMES)]
    inside, outside = [], []
    for _, p in people.iterrows():
        f = int(p["frame"])
        x1, y1, x2, y2 = (int(v) for v in (p["x1"], p["y1"], p["x2"], p["y2"]))
        inside.append(np.abs(np.diff(out[f][y1:y2, x1:x2], axis=0)).mean() /
                      max(np.abs(np.diff(src[f][y1:y2, x1:x2], axis=0)).mean(), 1e-6))
    mask = np.ones(src[0].shape[:2], bool)
    for _, p in people[people["frame"] == 0].iterrows():
        mask[max(0, int(p["y1"]) - 10):int(p["y2"]) + 10, max(0, int(p["x1"]) - 10):int(p["x2"]) + 10] = False
    outside = np.abs(out[0] - src[0])[mask].mean()
    assert np.median(inside) < 0.6  # detail (vertical gradients) inside people's boxes mostly gone
    assert outside < 4.0  # elsewhere only re-encoding noise


def test_recording_opens_in_the_real_web_viewer(baseline, tmp_path):
    """Rerun's web viewer in headless Chromium loads the recording and draws the blueprint's views."""
    import shutil

    pytest.importorskip("playwright")
    if not shutil.which("chromium"):
        pytest.skip("Debian's chromium is not installed (apt install chromium)")
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "pipelines"))
    from check_recording_in_browser import check

    out, _ = baseline
    rrd = next((out / "runs").glob("90000.00101/*/recording.rrd"))
    artifacts = Path(os.environ.get("TOPVIEW_ARTIFACTS", Path(__file__).resolve().parent.parent / "artifacts"))
    artifacts.mkdir(parents=True, exist_ok=True)
    shot = artifacts / "recording_in_web_viewer.png"  # kept for a person to look at
    result = check(rrd, shot, wait_s=90)  # an upper bound: it returns as soon as the video frame is drawn
    assert shot.stat().st_size > 20_000
    assert result["page"]["distinct_colours"] > 200 and result["views_drawn"], result
    assert result["video_decoded"], f"no video frame after {result['waited_s']} s: {result['camera_view']}"
    assert not [e for e in result["page_errors"] if "panicked" in e or "RuntimeError" in e], result["page_errors"]


def test_archive_layout_gives_camera_and_day_to_clips_whose_names_carry_neither(archive, tmp_path):
    """``clips.naming`` (default ``{date}/{camera_id}/*.mp4``): a third-party archive of ``<day>/<camera>/cam.mp4``
    runs as that camera (so its tracks are georeferenced), on that day only, and the same file name on two days
    gets two output folders instead of one overwriting the other."""
    import shutil

    root, _ = archive
    src = next((root / "archive" / DAY / CAMERAS[0].camera_id).glob("*.mp4"))
    days = (DAY, "2026-06-03")
    for day in days:
        folder = tmp_path / "archive" / day / CAMERAS[0].camera_id
        folder.mkdir(parents=True)
        for f in src.parent.glob(src.stem + ".*"):  # the clip and its replayed boxes
            shutil.copy(f, folder / ("cam" + f.name[len(src.stem):]))
    manifest = tmp_path / "data_manifest.yaml"
    manifest.write_text(yaml.safe_dump({
        "cameras": [{"id": CAMERAS[0].camera_id, "name": "x", "lat": CAMERAS[0].lat, "lon": CAMERAS[0].lon,
                     "heading_deg": CAMERAS[0].heading_deg}],
        "clips": {"archive_root": "archive", "glob": "**/*.mp4"},
        "detector": {"model": "replay:auto?noise=0.03&miss=0.1&fp=0.3&seed=1"}}))
    out = tmp_path / "out"
    for day in days:
        code = main(["nightly", "--manifest", str(manifest), "--date", day, "--out", str(out), "-q", "--no-rerun",
                     "--max-frames", "30"])
        assert code == 0
        entries = [json.loads(line) for line in (out / "ledger" / f"{day}.jsonl").read_text().splitlines()]
        clips = [e for e in entries if e.get("status") == "done"]
        assert len(clips) == 1 and clips[0]["camera_id"] == CAMERAS[0].camera_id
        assert f"/{day}/" in clips[0]["clip"]
    folders = sorted(p.name for p in (out / "runs" / CAMERAS[0].camera_id).iterdir())
    assert folders == [f"{d}_cam" for d in days]
    tracks = pd.read_parquet(out / "runs" / CAMERAS[0].camera_id / f"{DAY}_cam" / "tracks.parquet")
    assert len(tracks) and tracks["easting"].notna().mean() > 0.5


def test_a_bad_camera_entry_is_left_out_and_its_clips_still_run(archive, tmp_path):
    """One camera's broken manifest entry (a heading of 400 deg) does not stop the night: the entry is left out
    and named in the summary and each of its clips' run.json, its clips run without it (no heading, so no map
    positions), the other cameras keep theirs, a folder the glob matches is no clip, and the exit code is 1."""
    import shutil

    root, _ = archive
    for pose in CAMERAS:
        shutil.copytree(root / "archive" / DAY / pose.camera_id, tmp_path / "archive" / DAY / pose.camera_id)
    (tmp_path / "archive" / DAY / CAMERAS[0].camera_id / "not-a-clip.mp4").mkdir()
    entries = [{"id": p.camera_id, "name": p.name, "lat": p.lat, "lon": p.lon, "heading_deg": p.heading_deg}
               for p in CAMERAS]
    entries[1]["heading_deg"] = 400.0
    manifest = tmp_path / "data_manifest.yaml"
    manifest.write_text(yaml.safe_dump({"cameras": entries, "clips": {"archive_root": "archive", "glob": "**/*.mp4"},
                                        "detector": {"model": "replay:auto?noise=0.03&miss=0.1&fp=0.3&seed=1"}}))
    out = tmp_path / "out"
    assert nightly(manifest, out, "--workers", "1", "--no-rerun", "--max-frames", "30") == 1
    summary = json.loads((out / f"nightly_{DAY}.json").read_text())
    assert (summary["done"], summary["failed"]) == (3, 0)
    assert len(summary["manifest_problems"]) == 1 and "cameras[1].heading_deg" in summary["manifest_problems"][0]
    runs = {p.parent.parent.name: p.parent for p in (out / "runs").glob("*/*/run.json")}
    assert sorted(runs) == sorted(p.camera_id for p in CAMERAS)
    warnings = json.loads((runs[CAMERAS[1].camera_id] / "run.json").read_text())["warnings"]
    assert any("entry in the manifest is left out" in w and "heading_deg" in w for w in warnings), warnings
    on_map = {cam: pd.read_parquet(folder / "tracks.parquet")["lon"].notna().mean() for cam, folder in runs.items()}
    assert on_map[CAMERAS[1].camera_id] == 0
    assert on_map[CAMERAS[0].camera_id] > 0.5 and on_map[CAMERAS[2].camera_id] > 0.5


def test_unknown_naming_field_is_a_manifest_error(tmp_path):
    from topview.io.manifest import ManifestError, load_manifest

    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump({"clips": {"archive_root": ".", "naming": "{day}/{camera_id}/*.mp4"}}))
    with pytest.raises(ManifestError, match=r"clips\.naming.*unknown field \{day\}"):
        load_manifest(path)


def test_missing_archive_is_an_error_and_an_empty_night_says_what_the_archive_holds(archive, tmp_path, capsys):
    root, manifest = archive
    gone = tmp_path / "m.yaml"
    gone.write_text(yaml.safe_dump({"clips": {"archive_root": str(tmp_path / "unmounted")}}))
    assert main(["nightly", "--manifest", str(gone), "--date", DAY, "--out", str(tmp_path / "o"), "-q"]) == 2
    assert f"clips.archive_root {tmp_path / 'unmounted'} is not a folder" in capsys.readouterr().err
    # a day with no clips (a typo in the date) still runs, and says which days the archive has
    assert main(["nightly", "--manifest", str(manifest), "--date", "2026-06-20", "--out", str(tmp_path / "o"),
                 "-q", "--no-rerun"]) == 0
    err = capsys.readouterr().err
    assert f"none of the 5 clips under {root / 'archive'}/**/*.mp4 is of 2026-06-20 (day {DAY})" in err, err


def test_a_missing_model_is_one_error_before_the_night_not_one_failure_per_clip(archive, tmp_path, monkeypatch,
                                                                              capsys):
    root, manifest = archive
    real = yaml.safe_load(manifest.read_text())
    m = tmp_path / "m.yaml"
    m.write_text(yaml.safe_dump({**real, "clips": {"archive_root": str(root / "archive"), "glob": "**/*.mp4"},
                                 "detector": {"model": "yolox_nano"}}))
    monkeypatch.setenv("TOPVIEW_MODELS", str(tmp_path / "no_models_here"))
    assert main(["nightly", "--manifest", str(m), "--date", DAY, "--out", str(tmp_path / "o"), "-q"]) == 2
    err = capsys.readouterr().err
    assert "model 'yolox_nano' (yolox_nano_416x416.onnx) not found" in err and str(tmp_path / "no_models_here") in err
    assert not (tmp_path / "o" / "ledger").exists()  # nothing ran, nothing recorded as failed


def _tree(folder: Path) -> dict[str, float]:
    return {str(p.relative_to(folder)): p.stat().st_mtime_ns for p in folder.rglob("*")} if folder.exists() else {}


def test_dry_run_says_what_the_night_would_do_and_runs_nothing(archive, baseline, tmp_path, capsys):
    """Against the baseline night's outputs: its three clips are done (the resume check the night makes), the
    corrupt one would run again (only decoding tells it is corrupt), the empty one would fail; the three cameras
    with a heading are on the map, the two unknown ones not. Nothing under OUT changes, and a fresh OUT is not
    even created. With another option (--no-frames, part of each clip's configuration) everything would run."""
    _, manifest = archive
    out, _ = baseline
    before = _tree(out)
    assert nightly(manifest, out, "--dry-run", "--json") == 1  # the empty clip would fail
    plan = json.loads(capsys.readouterr().out)
    assert _tree(out) == before
    actions = {Path(c["clip"]).name.split("_")[-1]: c["action"] for c in plan["clips"]}
    assert actions == {f"{p.camera_id}.mp4": "done" for p in CAMERAS} | {"90000.00104.mp4": "run",
                                                                        "90000.00105.mp4": "empty file"}
    cameras = {c["camera_id"]: c for c in plan["cameras"]}
    for pose in CAMERAS:
        assert cameras[pose.camera_id]["placement"] == f"heading_deg {pose.heading_deg:g}"
        assert cameras[pose.camera_id]["calibration"] == "automatic metric"
        assert (cameras[pose.camera_id]["clips"], cameras[pose.camera_id]["done"]) == (1, 1)
    assert cameras["90000.00104"]["placement"].startswith("off the map") and "not in the manifest" in \
        cameras["90000.00104"]["placement"]
    # the night's own outcome agrees: what was done is what the plan calls done
    done = {Path(e["clip"]).name.split("_")[-1] for e in ledger(out) if e["status"] == "done"}
    assert done == {name for name, action in actions.items() if action == "done"}

    fresh = tmp_path / "fresh"
    assert nightly(manifest, fresh, "--dry-run") == 1
    text = capsys.readouterr().out
    assert not fresh.exists()
    assert f"{DAY}: 5 clips of 5 cameras: 4 would run, 0 done already (skipped); 3 of 5 cameras on the map" in text
    assert nightly(manifest, out, "--dry-run", "--no-frames", "--json") == 1
    assert {c["action"] for c in json.loads(capsys.readouterr().out)["clips"]} == {"run", "empty file"}


def test_plan_names_each_way_a_camera_is_placed_and_calibrated():
    """The plan's placement follows the pipeline's order: a survey in a map CRS before a heading before a road
    bearing; no position or no heading leaves the camera off the map. The camera model: a survey, the paper's
    z / x, a saved metric camera or the automatic one."""
    from topview.batch.plan import calibration_source, map_placement
    from topview.io.manifest import Camera

    pos = {"id": "00001.03601", "lat": 51.5072, "lon": -0.1044}
    survey = {"image_points": [[0, 0], [10, 0], [10, 10], [0, 10]],
              "ground_points": [[-0.1044, 51.5072], [-0.1043, 51.5072], [-0.1043, 51.5073], [-0.1044, 51.5073]]}
    cases = [
        ({**pos, "heading_deg": 90.0, "calibration": {**survey, "ground_crs": "EPSG:4326"}}, "survey in EPSG:4326",
         "survey, 4 points"),
        ({**pos, "heading_deg": 90.0, "calibration": {"road_bearing_deg": 10.0}}, "heading_deg 90", "automatic metric"),
        ({**pos, "heading_deg": 10.0, "view": "South (Earls Court Road)"}, "heading_deg 10 (its heading 10 deg points "
         "170 deg away from what TfL's view text 'South (Earls Court Road)' says (180 deg): check heading_deg or "
         "calibration.road_bearing_deg (the road's bearing the way the camera looks along it), unless the text is "
         "from another time than the clip (presets move: half of TfL's compass words changed between its 2020 and "
         "2024 metadata))", "automatic metric"),
        ({**pos, "heading_deg": 200.0, "view": "South (Earls Court Road)"}, "heading_deg 200", "automatic metric"),
        ({**pos, "calibration": {"road_bearing_deg": 10.0}}, "road bearing 10 along the view + each clip's road "
         "direction", "automatic metric"),
        ({**pos, "calibration": {"road_bearing_deg": 10.0, "road_bearing_of": "traffic"}}, "one-way traffic bearing "
         "10 + each clip's road direction and vehicles' way", "automatic metric"),
        ({**pos, "calibration": {"road_bearing_deg": 10.0, "mode": "paper", "z": 1.4, "x": -20}},
         "off the map: counted in its own BEV metres (a road bearing needs a metric or surveyed camera, not paper "
         "mode)", "paper (z 1.4, x -20)"),
        ({"id": "00001.03601", "heading_deg": 90.0}, "off the map: counted in its own BEV metres (no lat/lon)",
         "automatic metric"),
        ({**pos, "calibration": {"focal_px": 400, "camera_height_m": 8, "tilt_deg": 10, "roll_deg": 0,
                                 "image_size": [352, 288], "pooled_clips": 3}},
         "off the map: counted in its own BEV metres (no heading)", "saved metric camera (pooled over 3 clips; other views alone)"),
    ]
    for entry, placement, calibration in cases:
        camera = Camera.model_validate(entry)
        assert (map_placement(camera), calibration_source(camera)) == (placement, calibration), entry
    assert map_placement(None).endswith("(camera not in the manifest or TfL's metadata)")


def test_plan_placement_agrees_with_what_the_night_then_maps(archive, tmp_path, capsys):
    """Three cameras without a heading: one with a road bearing (the night turns it by each clip's measured road
    direction), one with a road bearing in paper mode (whose trapezoid measures no road direction), one with
    neither. The plan calls only the first on the map, and the night's tracks have map coordinates for it alone."""
    import shutil

    root, _ = archive
    for pose in CAMERAS:
        shutil.copytree(root / "archive" / DAY / pose.camera_id, tmp_path / "archive" / DAY / pose.camera_id)
    entries = [{"id": p.camera_id, "name": p.name, "lat": p.lat, "lon": p.lon} for p in CAMERAS]
    entries[0]["calibration"] = {"road_bearing_deg": 30.0}
    entries[1]["calibration"] = {"road_bearing_deg": 30.0, "mode": "paper", "z": 1.2, "x": 0}
    manifest = tmp_path / "data_manifest.yaml"
    manifest.write_text(yaml.safe_dump({"cameras": entries, "clips": {"archive_root": "archive", "glob": "**/*.mp4"},
                                        "detector": {"model": "replay:auto?noise=0.03&miss=0.1&fp=0.3&seed=1"}}))
    out = tmp_path / "out"
    args = ("--workers", "1", "--no-rerun", "--max-frames", "30")
    assert nightly(manifest, out, *args, "--dry-run", "--json") == 0
    plan = {c["camera_id"]: c["placement"] for c in json.loads(capsys.readouterr().out)["cameras"]}
    planned_on_map = {cam for cam, placement in plan.items() if not placement.startswith("off the map")}
    assert planned_on_map == {CAMERAS[0].camera_id}
    assert nightly(manifest, out, *args) == 0
    mapped = {p.parent.parent.name for p in (out / "runs").glob("*/*/tracks.parquet")
              if pd.read_parquet(p)["lon"].notna().any()}
    assert mapped == planned_on_map
    # the paper-mode camera's run says why its road bearing placed nothing
    paper_run = next((out / "runs" / CAMERAS[1].camera_id).glob("*/run.json"))
    assert any("does not measure" in w for w in json.loads(paper_run.read_text())["warnings"])
    assert nightly(manifest, out, *args, "--dry-run") == 0
    assert f"{DAY}: 3 clips of 3 cameras: 0 would run, 3 done already" in capsys.readouterr().out
