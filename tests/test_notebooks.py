"""Every notebook runs top to bottom on the demo's outputs (a short demo run, built once)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("*.py"))


@pytest.fixture(scope="module")
def demo_out(tmp_path_factory):
    from topview.demo import main

    out = tmp_path_factory.mktemp("demo")
    assert main(["--out", str(out), "--frames", "100"]) == 0
    return out


def _execute(path: Path, demo: Path, monkeypatch):
    """Run a notebook on the outputs under ``demo`` and return it with its outputs; raises CellExecutionError,
    with the cell and traceback, on any error."""
    jupytext = pytest.importorskip("jupytext")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    monkeypatch.setenv("TOPVIEW_DEMO", str(demo))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = jupytext.read(path)
    nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                            resources={"metadata": {"path": str(path.parent)}}).execute()
    return nb


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs_on_the_demo_outputs(path, demo_out, monkeypatch):
    nb = _execute(path, demo_out, monkeypatch)
    outputs = [o for cell in nb.cells if cell.cell_type == "code" for o in cell.get("outputs", [])]
    assert any(o.get("output_type") in ("display_data", "execute_result") for o in outputs), "nothing shown"
    assert os.environ["TOPVIEW_DEMO"] == str(demo_out)


@pytest.fixture(scope="module")
def unmapped_day(demo_out, tmp_path_factory):
    """The demo's runs reported as if no camera had a heading (as TfL's cameras have none): every camera-day
    GeoPackage then holds contacts and hourly counts but nothing on the map."""
    import json
    import shutil

    import yaml

    from topview.cli import main

    out = tmp_path_factory.mktemp("unmapped")
    shutil.copytree(demo_out / "runs", out / "runs")
    for path in (out / "runs").glob("*/*/calibration.json"):
        path.write_text(json.dumps(json.loads(path.read_text()) | {"heading_deg": None}))
    manifest = yaml.safe_load((demo_out / "data_manifest.yaml").read_text())
    for cam in manifest["cameras"]:
        cam.pop("heading_deg", None)
    (out / "data_manifest.yaml").write_text(yaml.safe_dump(manifest))
    day = sorted((demo_out / "report").iterdir())[0].name
    assert main(["report", "--manifest", str(out / "data_manifest.yaml"), "--date", day, "--runs", str(out / "runs"),
                 "--out", str(out / "report")]) == 0
    return out


@pytest.mark.parametrize("stem", ["02_camera_day", "03_city_report"])
def test_report_notebooks_run_on_a_day_with_no_camera_on_the_map(stem, unmapped_day, monkeypatch):
    nb = _execute(next(p for p in NOTEBOOKS if p.stem == stem), unmapped_day, monkeypatch)
    text = "".join(str(o.get("text", "")) + str(o.get("data", {}).get("text/plain", ""))
                   for cell in nb.cells if cell.cell_type == "code" for o in cell.get("outputs", []))
    if stem == "02_camera_day":
        assert "no camera of this day is on the map" in text
    else:  # the road users by class, counted off the map too
        assert "cars_observed" in text and "bicycles_observed" in text
