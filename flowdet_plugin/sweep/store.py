"""A sweep's results on disk: DIR/runs/KEY.json per finished run (written atomically), DIR/runs/KEY/ its artefacts.

A run is done when its record exists with status ``ok``; rerunning the sweep skips it. Runs that
ended in an error are run again.
"""

from __future__ import annotations

import json
from pathlib import Path

from flowdet_plugin.common.atomic import atomic_write_json


class RunStore:
    """The run records and artefact folders of a sweep's output folder ``out`` (under ``out/runs``)."""

    def __init__(self, out: Path) -> None:
        self.runs = Path(out) / "runs"  # made by the first write: reading a store creates nothing

    def artefacts(self, key: str) -> Path:
        """The folder for run ``key``'s artefacts (not created)."""
        return self.runs / key

    def record(self, key: str) -> dict | None:
        """Run ``key``'s record, or None when it has none or the file is not valid JSON."""
        path = self.runs / f"{key}.json"
        if not path.exists():
            return None
        try:
            return json.loads(path.read_text())
        except json.JSONDecodeError:
            return None  # a foreign or damaged file: run it again

    def done(self, key: str) -> bool:
        """Whether run ``key`` finished with status ``ok``."""
        rec = self.record(key)
        return rec is not None and rec.get("status") == "ok"

    def write(self, key: str, record: dict) -> None:
        """Writes run ``key``'s record atomically."""
        self.runs.mkdir(parents=True, exist_ok=True)
        atomic_write_json(self.runs / f"{key}.json", record)
