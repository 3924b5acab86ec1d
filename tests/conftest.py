"""Shared fixtures. Tests that need ../shared (real data, model files) skip with a reason when it is absent."""

from __future__ import annotations

import os
from pathlib import Path

import pytest  # noqa: F401  (markers below)

ROOT = Path(__file__).resolve().parent.parent
SHARED = Path(os.environ.get("TOPVIEW_SHARED", ROOT.parent / "shared"))
DATA = SHARED / "data"
MODELS = Path(os.environ.get("TOPVIEW_MODELS", SHARED / "models"))
LABELLED = DATA / "jamcam_labelled"
CLIP_03601 = LABELLED / "videos" / "2019-06-28_13-02-35.503167_00001.03601.mp4"
GT_03601 = LABELLED / "mot_gt" / "2019-06-28_13-02-35.503167_00001.03601.txt"

needs_data = pytest.mark.skipif(not DATA.is_dir(), reason=f"real data not found at {DATA} (../shared absent)")

needs_models = pytest.mark.skipif(not (MODELS / "yolox_nano_416x416.onnx").is_file(),
                                  reason=f"model files not found in {MODELS} (../shared/models absent)")


def pipeline_module(name: str):
    """A module of ``pipelines/`` (scripts, not a package), imported for its functions."""
    import importlib
    import sys

    sys.path.insert(0, str(ROOT / "pipelines"))
    return importlib.import_module(name)


# Models resolve from the shared folder, never from a user cache or a download (set for the whole session,
# module-scoped fixtures included).
if MODELS.is_dir():
    os.environ["TOPVIEW_MODELS"] = str(MODELS)
os.environ["XDG_CACHE_HOME"] = "/nonexistent-topview-cache"
