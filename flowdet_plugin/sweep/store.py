"""A sweep's results on disk: DIR/runs/KEY.json per finished run (written atomically), DIR/runs/KEY/ its artefacts.

A run is done when its record exists with status ``ok``; rerunning the sweep skips it. Runs that
ended in an error are run again.
"""

from __future__ import annotations

import json
from pathlib import Path

from flowdet_plugin.common.atomic import atomic_write_json


class RunStore:
    def __init__(self, out: Path) -> None:
        self.runs = Path(out) / "runs"  # made by the first write: reading a store creates nothing

    def artefacts(self, key: str) -> Path:
        return self.runs / key

    def record(self, key: str) -> dict | None:
        path = self.runs / f"{key}.json"
        if not path.exists():
            return None
        try:
            return json.loads(path.read_text())
        except json.JSONDecodeError:
            return None  # a foreign or damaged file: run it again

    def done(self, key: str) -> bool:
        rec = self.record(key)
        return rec is not None and rec.get("status") == "ok"

    def write(self, key: str, record: dict) -> None:
        self.runs.mkdir(parents=True, exist_ok=True)
        atomic_write_json(self.runs / f"{key}.json", record)
