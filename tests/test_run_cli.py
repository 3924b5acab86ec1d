"""`topview run` end to end on a real clip: files written, read back, and checked."""

import json

import numpy as np
import pandas as pd
import pytest

from conftest import CLIP_03601, GT_03601, ROOT, needs_data, needs_models
from topview.cli import main
from topview.io.mot import read_mot
from topview.outputs.rerun_log import read_recording

FRAMES = 30


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    if not CLIP_03601.exists():
        pytest.skip("real clip not available (../shared absent)")
    out = tmp_path_factory.mktemp("out")
    code = main(["run", str(CLIP_03601), "--manifest", str(ROOT / "data_manifest.yaml"), "--out", str(out),
                 "--max-frames", str(FRAMES), "-q"])
    assert code == 0
    return out / "00001.03601" / CLIP_03601.stem


@needs_data
@needs_models
def test_outputs_exist_and_agree(run_dir):
    tracks = pd.read_parquet(run_dir / "tracks.parquet")
    assert list(tracks.columns[:9]) == ["frame", "t_s", "track_id", "class", "score", "x1", "y1", "x2", "y2"]
    assert tracks["frame"].between(0, FRAMES - 1).all()
    assert set(tracks["class"]) <= {"person", "bicycle", "car", "motorcycle", "bus", "truck"}
    mot = read_mot(run_dir / "tracks.mot.txt")
    assert len(mot) == len(tracks)
    np.testing.assert_allclose(mot[["x1", "y1", "x2", "y2"]].to_numpy(),
                               tracks[["x1", "y1", "x2", "y2"]].to_numpy(), atol=0.01)
    raw = (run_dir / "tracks.mot.txt").read_text().splitlines()[0].split(",")
    assert len(raw) == 10 and raw[7:] == ["-1", "-1", "-1"] and int(raw[0]) >= 1 and int(raw[1]) >= 1
    meta = json.loads((run_dir / "run.json").read_text())
    assert meta["frames"] == FRAMES and meta["camera_id"] == "00001.03601"
    # TfL gives no heading: the BEV is in metres but not on the map, and the run says so; so it does when the
    # focal length moves under half a pixel of resampling (calibration.json's stability), and of nothing else
    cal = json.loads((run_dir / "calibration.json").read_text())
    heading = [w for w in meta["warnings"] if "no heading_deg" in w]
    unstable = [w for w in meta["warnings"] if "focal length moves" in w]
    scale = [w for w in meta["warnings"] if "size evidence disagrees" in w]
    assert len(heading) == 1 and len(heading) + len(unstable) + len(scale) == len(meta["warnings"]), meta["warnings"]
    assert len(unstable) == (not cal["stability"]["stable"]), (cal["stability"], meta["warnings"])
    assert len(scale) == (cal["scale_rel_error"] >= 0.25), (cal["scale_rel_error"], meta["warnings"])
    if unstable:
        assert f"{cal['stability']['focal_ratio']:.2f}x" in unstable[0]


@needs_data
@needs_models
def test_geometry_columns_and_calibration(run_dir):
    tracks = pd.read_parquet(run_dir / "tracks.parquet")
    for col in ("orientation", "x_m", "y_m", "corners_px", "footprint_m", "ground_m_per_px", "speed_mps",
                "stationary", "easting", "lon"):
        assert col in tracks.columns, col
    assert tracks["x_m"].notna().mean() > 0.9
    assert set(tracks["orientation"]) <= {"turning left", "turning right", "moving straight", "side view"}
    assert len(tracks["corners_px"].iloc[0]) == 16 and len(tracks["footprint_m"].iloc[0]) == 8
    assert tracks["easting"].isna().all()  # no heading, no map position (not a made-up one)
    cal = json.loads((run_dir / "calibration.json").read_text())
    # what each VP estimator said is kept beside what auto made of it
    evidence = cal["scene"]["evidence"]
    assert evidence["lines"]["method"] == "lines" and evidence["motion"]["method"] == "motion"
    assert 0 <= evidence["motion"]["confidence"] <= 1
    assert cal["mode"] == "metric" and 2 <= cal["camera_height_m"] <= 30 and 0 < cal["confidence"] <= 1
    # slow, queued traffic on Blackfriars Rd (over the whole clip cars median 2.3 m/s): nothing at motorway speed
    assert tracks["speed_mps"].median() < 8 and tracks["speed_mps"].quantile(0.95) < 30
    # each measured speed states its error, between the calibration's across- and along-road ones
    measured = tracks["speed_mps"].notna()
    err = tracks.loc[measured, "speed_rel_error"]
    assert err.notna().all() and tracks.loc[~measured, "speed_rel_error"].isna().all()
    assert err.between(cal["across_road_rel_error"] - 1e-9, cal["along_road_rel_error"] + 1e-9).all()
    # the clip's speed check and precision count are those of its table; this view has neither problem
    implausible = int((tracks["heading_source"] == "road direction (speed implausible)").sum())
    walking = tracks[(tracks["class"] == "person") & measured & ~tracks["stationary"]]
    per_person = walking.groupby("track_id")["speed_mps"].median()
    assert cal["speed_check"] == {"measured": int(tracks["speed_mps"].notna().sum()) + implausible,
                                  "implausible": implausible, "implausible_share": 0.0,
                                  "walkers": len(per_person), "walking_off": False,
                                  "walking_mps": float(per_person.median()) if len(per_person) else None}
    assert cal["positions_beyond_precision"] == int((tracks["ground_m_per_px"] > 2.0).sum()) == 0
    assert tracks["ground_m_per_px"].between(0.01, 2.0).all()  # Blackfriars Rd from 12 m up: 0.1 m/px in the median


@needs_data
@needs_models
def test_tracks_follow_annotated_vehicles(run_dir):
    """The tracked boxes are real vehicles: most annotated near vehicles are covered in every frame."""
    from topview.evaluation.tracking import mot_metrics

    tracks = pd.read_parquet(run_dir / "tracks.parquet")
    gt = read_mot(GT_03601)
    gt = gt[gt["frame"] < FRAMES]
    m = mot_metrics(gt, tracks[tracks["class"] != "person"], FRAMES)
    assert m["MOTA"] > 0.25 and m["IDF1"] > 0.4, m


@needs_data
@needs_models
def test_recording_reads_back_with_rerun(run_dir):
    df = read_recording(run_dir / "recording.rrd", index="frame")
    assert sorted(df["frame"].tolist()) == list(range(FRAMES))
    cols = set(df.columns)
    for needed in ("/camera/video:AssetVideo:blob", "/camera/video:VideoFrameReference:timestamp",
                   "/camera/boxes:Boxes2D:centers", "/camera/boxes:Boxes2D:labels", "/camera:AnnotationContext:context"):
        assert needed in cols, needed
    tracks = pd.read_parquet(run_dir / "tracks.parquet")
    row = df.set_index("frame").loc[5]
    labels = sorted(row["/camera/boxes:Boxes2D:labels"])
    expected = sorted(f"{c} #{i}" for c, i in tracks[tracks["frame"] == 5][["class", "track_id"]].itertuples(index=False))
    assert labels == expected
    # each VP estimator's own VP is drawn beside auto's
    evidence = [np.asarray(v).tolist() for v in df["/camera/vp_evidence:Points2D:labels"].dropna()]
    assert evidence and "lines VP" in evidence[0], evidence[:1]
    # frame references step at the clip's 25 fps
    ts = [int(np.asarray(v)[0]) for v in df.sort_values("frame")["/camera/video:VideoFrameReference:timestamp"]]
    assert ts[:3] == [0, 40_000_000, 80_000_000]


@needs_data
@needs_models
def test_unknown_camera_still_runs_with_warning(tmp_path, caplog):
    clip = tmp_path / "clip_99999.99999.mp4"
    clip.write_bytes(CLIP_03601.read_bytes())
    code = main(["run", str(clip), "--manifest", str(ROOT / "data_manifest.yaml"), "--out", str(tmp_path / "o"),
                 "--max-frames", "5", "--no-rerun", "-q"])
    assert code == 0
    assert "99999.99999 is not in the manifest" in caplog.text
    meta = json.loads((tmp_path / "o" / "99999.99999" / clip.stem / "run.json").read_text())
    assert meta["warnings"]


@needs_data
def test_a_clip_whose_size_evidence_disagrees_is_warned_of(tmp_path, monkeypatch):
    """run.json warns when the clip's stated scale error reaches ``SCALE_ERROR_WARN`` (here lowered to 0, so the
    real clip's own error, whatever it is, counts), with that error and what fixes it."""
    from topview.camera import calibrate

    monkeypatch.setattr(calibrate, "SCALE_ERROR_WARN", 0.0)
    code = main(["run", str(CLIP_03601), "--manifest", str(ROOT / "data_manifest.yaml"), "--detector",
                 f"replay:{GT_03601}", "--out", str(tmp_path / "o"), "--max-frames", "25", "--no-rerun", "-q"])
    assert code == 0
    run = tmp_path / "o" / "00001.03601" / CLIP_03601.stem
    error = json.loads((run / "calibration.json").read_text())["scale_rel_error"]
    warned = [w for w in json.loads((run / "run.json").read_text())["warnings"] if "size evidence disagrees" in w]
    assert len(warned) == 1 and f"a {error:.0%} error on the camera's scale" in warned[0] and "--pool" in warned[0]


@needs_data
def test_bad_clip_among_good_is_reported_and_others_finish(tmp_path, capsys):
    bad = tmp_path / "broken_00001.03601.mp4"
    bad.write_bytes(b"\x00" * 100)
    code = main(["run", str(bad), str(CLIP_03601), "--manifest", str(ROOT / "data_manifest.yaml"),
                 "--detector", f"replay:{GT_03601}", "--out", str(tmp_path / "o"), "--max-frames", "5", "-q"])
    assert code == 1
    assert "broken_00001.03601.mp4: not a readable video" in capsys.readouterr().err
    assert (tmp_path / "o" / "00001.03601" / CLIP_03601.stem / "tracks.parquet").exists()


@needs_data
def test_a_truncated_clip_keeps_the_frames_before_the_damage(tmp_path):
    """An archive clip cut short (an interrupted copy; its index at the front, so it still opens) runs on the
    frames it has, and says how many of how many, rather than failing as a whole."""
    import av

    whole = tmp_path / "whole_00001.03601.mp4"
    with av.open(str(CLIP_03601)) as src, av.open(str(whole), "w", options={"movflags": "faststart"}) as dst:
        stream = dst.add_stream_from_template(src.streams.video[0])
        for packet in src.demux(src.streams.video[0]):
            if packet.dts is not None:
                packet.stream = stream
                dst.mux(packet)
    cut = tmp_path / "cut_00001.03601.mp4"
    cut.write_bytes(whole.read_bytes()[: int(whole.stat().st_size * 0.6)])
    code = main(["run", str(cut), "--manifest", str(ROOT / "data_manifest.yaml"), "--detector", f"replay:{GT_03601}",
                 "--out", str(tmp_path / "o"), "--no-rerun", "-q"])
    assert code == 0
    run = tmp_path / "o" / "00001.03601" / cut.stem
    meta = json.loads((run / "run.json").read_text())
    assert 0 < meta["frames"] < 242
    assert any(f"decoded {meta['frames']} of 242 frames" in w for w in meta["warnings"]), meta["warnings"]
    tracks = pd.read_parquet(run / "tracks.parquet")
    assert len(tracks) and tracks["frame"].max() < meta["frames"] and "x_m" in tracks


def test_bad_manifest_is_an_error_not_a_traceback(tmp_path, capsys, caplog):
    """A bad setting refuses the manifest (exit 2, naming the key); a bad camera entry is only left out, named."""
    bad = tmp_path / "m.yaml"
    bad.write_text("detector: {score_threshold: 2}\n")
    assert main(["run", "x.mp4", "--manifest", str(bad)]) == 2
    assert "detector.score_threshold" in capsys.readouterr().err
    bad.write_text("cameras: [{id: nope}]\n")
    assert main(["run", "x.mp4", "--manifest", str(bad)]) == 1  # the manifest is read; x.mp4 does not exist
    assert "cameras[0].id" in caplog.text and "left out" in caplog.text
    assert "x.mp4: file does not exist" in capsys.readouterr().err


@pytest.mark.parametrize("command", [["run", "x.mp4"], ["nightly", "--date", "2019-06-28"],
                                     ["report", "--date", "2019-06-28"]])
def test_an_output_folder_that_cannot_be_written_is_one_clear_error(tmp_path, capsys, command):
    """--out under a file (or on a read-only disk) is refused before any work, naming the folder: before, `run`
    raised NotADirectoryError's traceback once the first clip had been detected and tracked."""
    manifest = tmp_path / "m.yaml"
    manifest.write_text("{}\n")
    (tmp_path / "a_file").write_text("")
    out = tmp_path / "a_file" / "out"
    assert main([*command, "--manifest", str(manifest), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"cannot write outputs under {out}: Not a directory" in err and "Traceback" not in err


def test_a_dry_run_refuses_an_unwritable_output_folder_as_the_night_would_and_creates_nothing(tmp_path, capsys):
    manifest = tmp_path / "m.yaml"
    (tmp_path / "archive").mkdir()
    manifest.write_text("clips: {archive_root: archive, glob: '**/*.mp4'}\ndetector: {model: 'replay:auto'}\n")
    (tmp_path / "a_file").write_text("")
    night = ["nightly", "--date", "2019-06-28", "--manifest", str(manifest), "--dry-run", "--out"]
    assert main([*night, str(tmp_path / "a_file" / "out")]) == 2
    assert f"cannot write outputs under {tmp_path / 'a_file' / 'out'}: {tmp_path / 'a_file'} is not a folder" in \
        capsys.readouterr().err
    assert main([*night[:-2], "--json", "--out", str(tmp_path / "new" / "out")]) == 2  # --json without --dry-run
    assert "--json prints the plan of --dry-run" in capsys.readouterr().err
    assert main([*night, str(tmp_path / "new" / "out")]) == 0  # a quiet night, a folder the night would create
    captured = capsys.readouterr()
    assert "2019-06-28: 0 clips of 0 cameras" in captured.out and "no file matches" in captured.err
    assert not (tmp_path / "new").exists()


@needs_data
def test_default_output_root_is_the_manifests_so_the_day_report_finds_the_run(tmp_path, monkeypatch):
    """Without --out, ``topview run`` writes under the manifest's ``outputs.root`` (relative to the manifest),
    which is where ``topview report`` looks by default, not under the working directory."""
    import yaml

    manifest = tmp_path / "conf" / "m.yaml"
    manifest.parent.mkdir()
    manifest.write_text(yaml.safe_dump({"outputs": {"root": "../results"}}))
    monkeypatch.chdir(tmp_path)
    code = main(["run", str(CLIP_03601), "--manifest", str(manifest), "--detector", f"replay:{GT_03601}",
                 "--max-frames", "5", "--no-rerun", "-q"])
    assert code == 0
    assert (tmp_path / "results" / "00001.03601" / CLIP_03601.stem / "tracks.parquet").exists()
    assert not (tmp_path / "out").exists()


@needs_data
def test_camera_without_coordinates_runs_with_its_calibration_and_no_map_positions(tmp_path):
    """A manifest camera with no lat/lon (none here, none in TfL's metadata) is not an error: its clip runs,
    with BEV metres and a warning saying why the map columns are empty."""
    import yaml

    clip = tmp_path / "clip_99999.99999.mp4"
    clip.write_bytes(CLIP_03601.read_bytes())
    manifest = tmp_path / "m.yaml"
    manifest.write_text(yaml.safe_dump({"cameras": [{"id": "99999.99999", "heading_deg": 10.0}]}))
    assert main(["run", str(clip), "--manifest", str(manifest), "--detector", f"replay:{GT_03601}",
                 "--out", str(tmp_path / "o"), "--max-frames", "30", "--no-rerun", "-q"]) == 0
    run = tmp_path / "o" / "99999.99999" / clip.stem
    meta = json.loads((run / "run.json").read_text())
    assert any("99999.99999 has no lat/lon" in w for w in meta["warnings"]), meta["warnings"]
    tracks = pd.read_parquet(run / "tracks.parquet")
    assert tracks["x_m"].notna().mean() > 0.8 and tracks["easting"].isna().all()


@needs_data
def test_frame_stride_detects_every_third_frame_and_interpolates_the_rest(tmp_path):
    """``detector.frame_stride: 3``: only frames 0, 3, 6, ... are decoded to pixels and detected (here the
    annotations replayed as boxes), and the tracks still hold the frames between, interpolated close to where
    the annotators put the vehicles."""
    from topview.io.manifest import parse_manifest
    from topview.io.video import ClipReader
    from topview.pipeline import run_clip
    from topview.track.matching import iou_matrix

    with ClipReader(CLIP_03601) as a, ClipReader(CLIP_03601) as b:
        every = [f for f in a.frames(max_frames=10)]
        third = [f for f in b.frames(max_frames=10, stride=3)]
    assert [f.index for f in third] == [0, 3, 6, 9]
    assert all((f.image_bgr == every[f.index].image_bgr).all() for f in third)

    manifest = parse_manifest({"detector": {"frame_stride": 3}})
    result = run_clip(CLIP_03601, manifest, out_root=tmp_path, detector=f"replay:{GT_03601}", max_frames=60,
                      write_rerun=False, geometry=False)
    assert set(result.detections.frame) <= set(range(0, 60, 3))
    tracks, gt = result.tracks, read_mot(GT_03601)
    between = [f for f in range(1, 55) if f % 3]
    assert set(between) <= set(tracks["frame"])
    hits = []
    for f in between:
        g = gt[gt["frame"] == f][["x1", "y1", "x2", "y2"]].to_numpy()
        t = tracks[tracks["frame"] == f][["x1", "y1", "x2", "y2"]].to_numpy()
        if len(g) and len(t):
            hits.append((iou_matrix(g, t).max(1) >= 0.7).mean())
    assert np.mean(hits) > 0.9, np.mean(hits)


@needs_data
def test_a_clip_with_no_road_users_says_why_it_has_no_calibration(tmp_path):
    """A detector that finds nothing (an empty road at night): the run still writes its tables, and run.json says
    that with nothing tracked there is nothing to place and no calibration.json."""
    import yaml

    if not CLIP_03601.exists():
        pytest.skip("real clip not available (../shared absent)")
    empty = tmp_path / "nothing.txt"
    empty.write_text("")
    manifest = tmp_path / "m.yaml"
    manifest.write_text(yaml.safe_dump({"detector": {"model": f"replay:{empty}"}}))
    assert main(["run", str(CLIP_03601), "--manifest", str(manifest), "--out", str(tmp_path / "out"),
                 "--max-frames", "5", "--no-rerun", "-q"]) == 0
    run = tmp_path / "out" / "00001.03601" / CLIP_03601.stem
    assert pd.read_parquet(run / "tracks.parquet").empty and not (run / "calibration.json").exists()
    warnings = json.loads((run / "run.json").read_text())["warnings"]
    assert any("no road user was tracked in its 5 frames" in w for w in warnings), warnings
