"""The README's "From Python" block runs as written, on a real JamCam clip and a real TfL still."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import DATA, ROOT, needs_data, needs_models

CLIP = DATA / "jamcam_clips" / "00001.07307-clip2.mp4"
STILL = DATA / "stills" / "time_series" / "TfL-images-20200501-0040-00001.08859.jpg"


def python_block(heading: str) -> str:
    """The first ```python block after ``heading`` in the README."""
    text = (ROOT / "README.md").read_text()
    start = text.index(heading)
    match = re.search(r"```python\n(.*?)```", text[start:], re.S)
    assert match, f"no python block under {heading!r}"
    return match.group(1)


@needs_data
@needs_models
def test_readme_python_block_runs_on_a_real_clip_and_still(tmp_path, monkeypatch):
    code = python_block("### From Python")
    placeholder = 'CLIP, STILL = Path("clip.mp4"), Path("still.jpg")'
    assert placeholder in code  # the one line a reader changes
    code = code.replace(placeholder, f'CLIP, STILL = Path("{CLIP}"), Path("{STILL}")')
    # run from the checkout, as the README's commands are, with the outputs in a temporary folder
    assert 'load_manifest("data_manifest.yaml")' in code and 'out_root="out"' in code
    code = code.replace('out_root="out"', f'out_root="{tmp_path / "out"}"')
    monkeypatch.chdir(ROOT)
    scope: dict = {}
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(compile(code, "README.md", "exec"), scope)  # noqa: S102 - the README's own example

    # the clip's outputs where the README says, read back: vehicles tracked on Upper St (07307) and placed
    tracks = pd.read_parquet(tmp_path / "out" / "00001.07307" / CLIP.stem / "tracks.parquet")
    assert Path(scope["result"].out_dir) == tmp_path / "out" / "00001.07307" / CLIP.stem
    assert tracks["track_id"].nunique() >= 10 and tracks["class"].isin(["car", "bus", "truck"]).mean() > 0.8
    placed = tracks.dropna(subset=["x_m", "y_m"])
    assert len(placed) > 0.5 * len(tracks) and (placed["y_m"] > 0).all()  # in front of the camera
    assert not (tmp_path / "out" / "00001.07307" / CLIP.stem / "recording.rrd").exists()  # write_rerun=False

    # the still's camera: a street camera's height, and the two pixels on the ground in front of it, the one
    # lower in the image nearer; the camera maps them back to the same pixels
    calibration = scope["calibration"]
    assert 3 <= calibration.as_json()["camera_height_m"] <= 30
    ground = calibration.to_ground([[176, 250], [100, 200]])
    assert np.isfinite(ground).all() and (ground[:, 1] > 0).all() and ground[0, 1] < ground[1, 1]
    assert calibration.to_image(ground) == pytest.approx(np.array([[176, 250], [100, 200]]), abs=0.5)
    assert "car" in printed.getvalue()


@needs_data
def test_calibrate_clip_takes_no_road_users_as_none():
    """A still whose detector is missing has no road users (``road_users_in_still`` gives None): the camera is
    still estimated, from the lines and the lane markings, as with an empty table."""
    import cv2

    from topview.camera.select import calibrate_clip

    still = cv2.imread(str(STILL))
    none, _ = calibrate_clip(still, None)
    empty, _ = calibrate_clip(still, pd.DataFrame(columns=["frame", "track_id", "class", "x1", "y1", "x2", "y2"]))
    assert none.as_json()["focal_px"] == pytest.approx(empty.as_json()["focal_px"])
    assert none.as_json()["camera_height_m"] == pytest.approx(empty.as_json()["camera_height_m"])
