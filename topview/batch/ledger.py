"""The run ledger: one JSON line per clip outcome (done, failed, skipped), appended as tasks finish.

Append-only, so a killed run keeps every line written before the kill; a torn last line is ignored on reading.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path


class Ledger:
    def __init__(self, path: Path | str):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)

    def append(self, entry: dict) -> None:
        with self.path.open("a") as f:
            f.write(json.dumps(entry, default=str) + "\n")
            f.flush()

    def read(self) -> list[dict]:
        if not self.path.exists():
            return []
        out = []
        for line in self.path.read_text().splitlines():
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:  # the line a kill cut short
                continue
        return out


def summarise(entries: list[dict]) -> dict:
    counts = Counter(e["status"] for e in entries)
    return {"done": counts.get("done", 0), "failed": counts.get("failed", 0), "skipped": counts.get("skipped", 0),
            "failures": [{k: e.get(k) for k in ("clip", "stage", "error")} for e in entries
                         if e["status"] == "failed"]}
