"""Content keys of sweep and scenario-test runs: a stored run is reused only when nothing it depends on changed.

A run's key hashes its parameters, the content it runs (a scenario's resolved spec, every field, criteria
included; a protocol case's task carries its expanded case and the suite's driving function itself), the
digest of flowdet's own code (every file of its packages: source, package data, shipped weights) and the
SHA-256 of each weights file the run loads (the actions' detectors, and the REINFORCE policy when that
is the policy); a user's detector by its digest (``params["detector"]``: the ONNX model and its layout file, or
the Python file and the class; ``detectors/user.py``), where it lies left out with the other ``locations``.
Never a version string, and for a protocol case never a path: the same suite under
another path or file name gives the same keys. Editing any of them gives a new key: the run is done
again and the earlier record stays beside it in ``runs/``, no longer read.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from flowdet_plugin.common.file_digest import file_digest
from flowdet_plugin.selection.action_sets import action_set
from flowdet_plugin.sweep.backends import package_dirs
from scenarios.catalogue import ScenarioError, load_scenario

SKIPPED_SUFFIXES = (".pyc", ".pyo")  # bytecode follows from the source


def code_digest() -> str:
    """SHA-256 over every file of flowdet's packages (relative path and bytes, in path order), bytecode
    caches left out: any edit to the code, its data or its shipped weights changes it."""
    digest = hashlib.sha256()
    for folder in map(Path, package_dirs()):
        files = sorted(
            p
            for p in folder.rglob("*")
            if p.is_file() and "__pycache__" not in p.parts and p.suffix not in SKIPPED_SUFFIXES
        )
        for path in files:
            digest.update(f"{folder.name}/{path.relative_to(folder).as_posix()}\0".encode())
            digest.update(file_digest(path).encode())
    return digest.hexdigest()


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


def keyed_tasks(tasks: list[dict]) -> list[tuple[str, dict]]:
    """(content key, parameters) of each task, in order."""
    scenarios: dict[str, dict] = {}
    weights: dict[tuple[str, str], dict] = {}
    code = code_digest()
    keyed = []
    for params in tasks:
        # where a user's file lies is not what it is: its digest is in the params (locations stay out)
        content = {"params": {k: v for k, v in params.items() if k != "locations"}, "code": code}
        if params["kind"] != "protocol":  # a protocol task carries its case: its params are its content
            where = params["scenario"]
            if where not in scenarios:
                scenarios[where] = scenario_content(where)
            content["scenario"] = scenarios[where]
        used = (params["policy"], params["actions"])
        if used not in weights:
            weights[used] = weights_used(*used)
        content["weights"] = weights[used]
        keyed.append((hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()[:16], params))
    return keyed
