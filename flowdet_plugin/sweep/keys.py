"""Content keys of sweep and scenario-test runs: a stored run is reused only when nothing it depends on changed.

A run's key hashes its parameters, the resolved scenario spec (every field, criteria included; for a
protocol case the expanded case and the suite's driving function), the
flowdet version and the SHA-256 of each weights file the run loads (the actions' detectors, and the
REINFORCE policy when that is the policy). Editing any of them gives a new key: the run is done
again and the earlier record stays beside it in ``runs/``, no longer read.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from flowdet_plugin.common.file_digest import file_digest
from flowdet_plugin.export.staging import package_version
from flowdet_plugin.selection.action_sets import action_set
from scenarios.catalogue import ScenarioError, load_scenario


def weights_used(policy: str, actions: str) -> dict[str, str]:
    """Name -> SHA-256 of every weights file a run of ``policy`` over the action set ``actions`` loads."""
    from flowdet_plugin.detectors.model import weights_path
    from flowdet_plugin.selection.reinforce import POLICY_WEIGHTS

    files = {a.detector: weights_path(a.detector) for a in action_set(actions)}
    if policy == "reinforce":
        files["reinforce"] = POLICY_WEIGHTS
    return {name: file_digest(path) for name, path in sorted(files.items())}


def scenario_content(name_or_path: str) -> dict:
    """The resolved spec; for a file that no longer parses, the digest of its bytes (the run then fails on its own)."""
    try:
        return load_scenario(name_or_path).model_dump(mode="json")
    except ScenarioError:
        path = Path(name_or_path)
        return {"unreadable": file_digest(path) if path.is_file() else None}


def case_content(suite_ref: str, case: str) -> dict:
    """A protocol case as run: its expanded scenario, parameters and scoring, and the suite's function."""
    from flowdet_plugin.protocols.cases import expand
    from flowdet_plugin.protocols.suite import SuiteError, load_suite

    try:
        suite = load_suite(suite_ref)
    except SuiteError:
        path = Path(suite_ref)
        return {"unreadable": file_digest(path) if path.is_file() else None}
    found = [c.model_dump(mode="json") for c in expand(suite) if c.name == case]
    return {"case": found[0] if found else None, "function": suite.function.model_dump(mode="json")}


def keyed_tasks(tasks: list[dict]) -> list[tuple[str, dict]]:
    """(content key, parameters) of each task, in order."""
    scenarios: dict[str, dict] = {}
    weights: dict[str, dict] = {}
    version = package_version()
    keyed = []
    for params in tasks:
        where = (params["scenario"], params.get("case"))
        if where not in scenarios:
            scenarios[where] = case_content(*where) if params["kind"] == "protocol" else scenario_content(where[0])
        used = (params["policy"], params["actions"])
        if used not in weights:
            weights[used] = weights_used(*used)
        content = {
            "params": params,
            "scenario": scenarios[where],
            "flowdet": version,
            "weights": weights[used],
        }
        keyed.append((hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()[:16], params))
    return keyed
