"""A camera that moves during a clip (topview.camera.steady): real JamCam clips stay one view; cuts between two
real clips, and pans and zooms over one, are found; the pipeline calibrates and places only the steady view."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pandas as pd
import pytest

from conftest import DATA, LABELLED, needs_data
from topview.camera.steady import steady_view
from topview.geometry.observations import OTHER_VIEW
from topview.io.manifest import parse_manifest
from topview.io.mot import read_mot
from topview.io.video import ClipReader

CLIP_07355 = LABELLED / "videos" / "2019-06-28_13-02-51.477310_00001.07355.mp4"
GT_07355 = LABELLED / "mot_gt" / "2019-06-28_13-02-51.477310_00001.07355.txt"
CLIP_03601 = LABELLED / "videos" / "2019-06-28_13-02-35.503167_00001.03601.mp4"
GT_03601 = LABELLED / "mot_gt" / "2019-06-28_13-02-35.503167_00001.03601.txt"
FPS = 25.0

pytestmark = needs_data


def frames_of(clip, n=240) -> list[np.ndarray]:
    with ClipReader(clip) as reader:
        return [f.image_bgr for f in reader.frames(max_frames=n)]


def write_clip(frames: list[np.ndarray], path) -> None:
    import av

    with av.open(str(path), "w") as out:
        stream = out.add_stream("libx264", rate=int(FPS))
        stream.width, stream.height, stream.pix_fmt = frames[0].shape[1], frames[0].shape[0], "yuv420p"
        for f in frames:
            out.mux(stream.encode(av.VideoFrame.from_ndarray(f, format="bgr24")))
        out.mux(stream.encode())


def moved_view(frames, start: int, stop: int, dx: float = 0.0, dy: float = 0.0, zoom_from: float = 1.25,
               zoom_to: float | None = None) -> list[np.ndarray]:
    """The clip seen through a PTZ move between frames ``start`` and ``stop``: a crop of the frame enlarged
    ``zoom_from`` times that pans by (dx, dy) px and zooms to ``zoom_to``."""
    h, w = frames[0].shape[:2]
    out = []
    for i, f in enumerate(frames):
        a = float(np.clip((i - start) / max(stop - start, 1), 0, 1))
        z = zoom_from if zoom_to is None else zoom_from + a * (zoom_to - zoom_from)
        big = cv2.resize(f, None, fx=z, fy=z, interpolation=cv2.INTER_LINEAR)
        ox, oy = int(round(a * dx)), int(round(a * dy))
        out.append(big[oy:oy + h, ox:ox + w].copy())
    return out


REAL_CLIPS = sorted((DATA / "jamcam_clips").glob("*.mp4")) + sorted((LABELLED / "videos").glob("*.mp4"))


@pytest.mark.parametrize("clip", REAL_CLIPS, ids=lambda p: p.stem[-11:])
def test_real_clips_hold_one_view(clip):
    steady = steady_view(clip)
    assert not steady.interrupted, steady.as_json()
    assert steady.spans == [(0, steady.frames - 1)]
    assert steady.background is None  # the pipeline keeps its usual background


def test_a_cut_between_two_cameras_is_found_at_its_frame(tmp_path):
    a, b = frames_of(CLIP_07355), frames_of(CLIP_03601)
    write_clip(a[:160] + b[160:], tmp_path / "cut.mp4")
    steady = steady_view(tmp_path / "cut.mp4")
    assert steady.moved_s == [(6.4, 6.4)]  # frame 160 at 25 fps, a cut with no motion before it
    assert steady.spans == [(0, 159)]
    assert steady.usable
    # the longer side wins
    write_clip(a[:80] + b[80:], tmp_path / "cut_early.mp4")
    later = steady_view(tmp_path / "cut_early.mp4")
    assert later.spans == [(80, 239)]
    # its background is the second camera's view
    from topview.camera.view import background_signature, clip_background, view_similarity

    seen = background_signature(later.background)
    assert view_similarity(seen, background_signature(clip_background(CLIP_03601))) > \
        view_similarity(seen, background_signature(clip_background(CLIP_07355)))


@pytest.mark.parametrize("move", [dict(start=100, stop=137, dx=60, dy=8), dict(start=100, stop=150, dx=20, dy=5),
                                  dict(start=100, stop=125, zoom_from=1.0, zoom_to=1.4)],
                         ids=["pan 60 px in 1.5 s", "pan 20 px in 2 s", "zoom 1.4x in 1 s"])
def test_a_pan_or_zoom_is_left_out_of_the_steady_view(tmp_path, move):
    frames = frames_of(CLIP_07355)
    write_clip(moved_view(frames, **move), tmp_path / "moved.mp4")
    steady = steady_view(tmp_path / "moved.mp4")
    assert steady.interrupted
    t0, t1 = move["start"] / FPS, move["stop"] / FPS
    assert any(a <= t1 and b >= t0 for a, b in steady.moved_s), steady.moved_s  # said where it moved
    inside = np.concatenate([np.arange(a, b + 1) for a, b in steady.spans])
    assert not ((inside > move["start"]) & (inside < move["stop"])).any(), steady.as_json()
    assert steady.usable and len(inside) >= 80


def test_a_placeholder_card_is_no_view_however_long(tmp_path):
    """3.6 s of 07355, then 6 s of TfL's real "camera unavailable" card (a real still): the card is longer, but
    it is no view, and the clip's view is 07355's; a corrupt frame's smear likewise."""
    from topview.camera.steady import _gray, shows_no_view

    card = cv2.imread(str(DATA / "stills" / "failing_images" / "TfL-images_20200501_0520_00001.06592.jpg"))
    smear = cv2.imread(str(DATA / "stills" / "failing_images" / "TfL-images_20200504_0240_00001.08859.jpg"))
    assert shows_no_view(card, _gray(card)) and shows_no_view(smear, _gray(smear))
    frames = frames_of(CLIP_07355)
    assert not any(shows_no_view(f, _gray(f)) for f in frames[::5])
    write_clip(frames[:90] + [card] * 150, tmp_path / "card.mp4")
    steady = steady_view(tmp_path / "card.mp4")
    assert steady.spans == [(0, 89)] and steady.moved_s == [] and steady.no_view_s == [(3.6, 9.56)]
    assert steady.usable and "it showed no view at 3.6-9.6 s (a TfL placeholder card" in steady.warning("c.mp4")


def test_the_same_view_enlarged_without_moving_is_steady(tmp_path):
    write_clip(moved_view(frames_of(CLIP_07355), 0, 1), tmp_path / "still.mp4")  # the move's resampling alone
    assert not steady_view(tmp_path / "still.mp4").interrupted


def _replay_table(parts, path):
    """A MOT file of the ground truths of clip pieces: (mot path, first frame, stop frame, id offset)."""
    rows = []
    for mot, first, stop, offset in parts:
        g = read_mot(mot)
        g = g[(g["frame"] >= first) & (g["frame"] < stop)]
        rows.append(np.column_stack([g["frame"] + 1, g["track_id"] + offset, g["x1"], g["y1"], g["x2"] - g["x1"],
                                     g["y2"] - g["y1"], np.ones(len(g)), -np.ones((len(g), 3))]))
    np.savetxt(path, np.vstack(rows), fmt="%d,%d,%.2f,%.2f,%.2f,%.2f,%d,%d,%d,%d")
    return path


def test_the_pipeline_calibrates_and_places_only_the_steady_view(tmp_path):
    """07355 for 6.4 s, then camera 03601's view: the camera is 07355's, within 2.5 deg of the VP its annotated
    tracks give, and 03601's road users are not placed through it."""
    from topview.pipeline import run_clip
    from topview.vp.tracks import estimate_tracks
    from topview.vp.types import ray_angle_deg

    a, b = frames_of(CLIP_07355), frames_of(CLIP_03601)
    write_clip(a[:160] + b[160:], tmp_path / "cut.mp4")
    mot = _replay_table([(GT_07355, 0, 160, 0), (GT_03601, 160, 240, 1000)], tmp_path / "cut.gt.txt")
    result = run_clip(tmp_path / "cut.mp4", out_root=tmp_path / "out", detector=f"replay:{mot}", write_rerun=False)
    assert any("the camera moved during the clip" in w and "frames 0-159" in w for w in result.warnings)
    cal = json.loads((result.out_dir / "calibration.json").read_text())
    assert cal["steady_view"] == {"view_frames": [[0, 159]], "frames": 240, "moved_s": [[6.4, 6.4]], "no_view_s": []}
    truth = estimate_tracks(read_mot(GT_07355).assign(**{"class": "car"}), 352, 288, margin_frac=0.0,
                            edge_cut=True).vp
    assert ray_angle_deg(cal["vp"], truth, 352, 288) < 2.5
    obs = pd.read_parquet(result.out_dir / "tracks.parquet")
    after, before = obs[obs["frame"] >= 160], obs[obs["frame"] < 160]
    assert len(after) > 500 and len(before) > 1000
    assert after["x_m"].isna().all() and after["speed_mps"].isna().all() and not after["stationary"].any()
    assert (after["heading_source"] == OTHER_VIEW).all()
    assert np.isfinite(before["x_m"]).mean() > 0.95
    assert (before["heading_source"] != OTHER_VIEW).all()


def test_a_camera_that_comes_back_to_its_view_is_placed_in_both_spans(tmp_path):
    """07355's view, 03601's for 4 s, 07355's again (a PTZ camera back at its preset): 07355's 5.6 s win."""
    from topview.pipeline import run_clip

    a, b = frames_of(CLIP_07355), frames_of(CLIP_03601)
    clip = tmp_path / "2019-06-28_13-02-51.000000_00001.07355.mp4"  # a TfL name: camera id and start time
    write_clip(a[:70] + b[70:170] + a[170:], clip)
    steady = steady_view(clip)
    assert steady.spans == [(0, 69), (170, 239)] and steady.moved_s == [(2.8, 2.8), (6.8, 6.8)]
    mot = _replay_table([(GT_07355, 0, 70, 0), (GT_03601, 70, 170, 1000), (GT_07355, 170, 240, 0)],
                        tmp_path / "back.gt.txt")
    manifest = parse_manifest({"cameras": [{"id": "00001.07355", "lat": 51.5, "lon": -0.1}]})
    result = run_clip(clip, manifest, out_root=tmp_path / "out", detector=f"replay:{mot}", write_rerun=False)
    assert any("frames 0-69 and 170-239 (5.6 s, the view it held longest)" in w for w in result.warnings)
    obs = pd.read_parquet(result.out_dir / "tracks.parquet")
    away = obs["frame"].between(70, 169)
    assert obs.loc[away, "x_m"].isna().all() and (obs.loc[away, "heading_source"] == OTHER_VIEW).all()
    for span in ((0, 69), (170, 239)):
        placed = obs[obs["frame"].between(*span)]
        assert len(placed) > 300 and np.isfinite(placed["x_m"]).mean() > 0.95
    # a reviewer of the recording reads it in its camera text
    from topview.outputs.rerun_log import calibration_markdown

    text = calibration_markdown(json.loads((result.out_dir / "calibration.json").read_text()))
    assert "| **camera moved** | at 2.8 s, 6.8 s: only frames 0-69 and 170-239 calibrated and placed |" in text
    # ... and the day's report counts the clip and says what its counts leave out
    from datetime import date

    from topview.daily import analyse_day

    day = analyse_day(manifest, date(2019, 6, 28), tmp_path / "report", runs_root=tmp_path / "out")
    assert int(day.cameras.set_index("camera_id").loc["00001.07355", "moved_clips"]) == 1
    assert any("00001.07355: the camera moved (a PTZ pan, zoom or preset change) or showed no view during 1 of its "
               "clips" in p for p in day.problems)


def test_a_clip_that_holds_no_view_long_enough_is_not_calibrated(tmp_path):
    a, b = frames_of(CLIP_07355, 120), frames_of(CLIP_03601, 120)
    c = frames_of(DATA / "jamcam_clips" / "00001.09731-clip4.mp4", 120)
    write_clip(a[:40] + b[40:80] + c[80:120], tmp_path / "swinging.mp4")  # three cameras' views, 1.6 s each
    steady = steady_view(tmp_path / "swinging.mp4")
    assert steady.interrupted and not steady.usable
    from topview.pipeline import run_clip

    mot = _replay_table([(GT_07355, 0, 40, 0), (GT_03601, 40, 80, 1000)], tmp_path / "swinging.gt.txt")
    result = run_clip(tmp_path / "swinging.mp4", out_root=tmp_path / "out", detector=f"replay:{mot}",
                      write_rerun=False)
    assert any("held no view for 2 s or half the clip" in w for w in result.warnings)
    assert not (result.out_dir / "calibration.json").exists()
    obs = pd.read_parquet(result.out_dir / "tracks.parquet")
    assert len(obs) > 300 and "x_m" not in obs  # the tracks are kept, unplaced


def test_a_short_clip_that_never_moved_is_calibrated():
    steady = steady_view(CLIP_07355, max_frames=30)  # 1.2 s, under the 2 s a moved camera's view needs
    assert not steady.interrupted and steady.usable and (steady.spans, steady.frames) == ([(0, 29)], 30)


def test_a_synthetic_scene_flat_shaded_is_a_view(tmp_path):
    """A 2 s synthetic 704x576 clip: its flat-shaded road is a third of the frame in one grey once averaged, but
    it is a view, not TfL's placeholder card (as CI found when the test looked at the averaged copy)."""
    from topview.synth import GeoPose, make_scene, render_clip

    pose = GeoPose("90000.00301", "Synthetic: Aldwych", 51.5128, -0.1175, 80.0)
    clip = render_clip(make_scene(503, frames=50, size=(704, 576)), tmp_path, pose)
    steady = steady_view(clip.video)
    assert not steady.interrupted and steady.spans == [(0, 49)], steady.as_json()
