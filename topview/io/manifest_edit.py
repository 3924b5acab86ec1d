"""Write a camera's hand-set calibration into ``data_manifest.yaml``, keeping its comments, order and layout.

ruamel.yaml's round-trip mode edits the parsed document in place; the result is validated by the manifest schema
before it replaces the file, so a save can never leave an unreadable manifest.
"""

from __future__ import annotations

from pathlib import Path

from topview.outputs.atomic import atomic_path


def save_camera_overrides(path: Path | str, camera_id: str, calibration: dict | None = None,
                          heading_deg: float | None = None, defaults: dict | None = None) -> None:
    """Set ``cameras[id=camera_id].calibration`` keys (and ``heading_deg``); add the camera entry if missing
    (``defaults`` gives its name / lat / lon)."""
    from ruamel.yaml import YAML

    from topview.io.manifest import load_manifest

    path = Path(path)
    yaml = YAML()  # round-trip: comments, key order, quoting kept
    yaml.preserve_quotes = True
    yaml.indent(mapping=2, sequence=4, offset=2)  # the manifest's own style: "cameras:\n  - id: ..."
    yaml.width = 4096  # never re-wrap long flow mappings
    doc = yaml.load(path.read_text()) or {}
    cameras = doc.setdefault("cameras", [])
    entry = next((c for c in cameras if str(c.get("id")) == camera_id), None)
    if entry is None:
        entry = {"id": camera_id, **(defaults or {})}
        cameras.append(entry)
        entry = cameras[-1]
    if heading_deg is not None:
        entry["heading_deg"] = round(float(heading_deg) % 360, 3)
    if calibration:
        block = entry.setdefault("calibration", {})
        for key, value in calibration.items():
            if value is None:  # e.g. no lens distortion: a stale value from an earlier save goes
                block.pop(key, None)
            else:
                block[key] = round(float(value), 4) if isinstance(value, float) else value
    with atomic_path(path) as tmp:
        with tmp.open("w") as f:
            yaml.dump(doc, f)
        load_manifest(tmp)  # raises ManifestError (and the original stays) if the edit broke the schema
