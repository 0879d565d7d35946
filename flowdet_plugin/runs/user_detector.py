"""A user's detector in a run: the actions that run it, and their latency, calibrated at first use and cached.

``detector_setup`` is ``operating_setup`` with a user's detector (``detectors/user.py``) in place of ODN's
network: every action that ran ``tiny`` runs it (``action_sets.with_detector``), and each such action's cost in
the platform's profile is multiplied by its cost ratio, its cycle with the user's detector over its cycle with
ours (``perception/detector_costs.py``). The ratios are timed on this machine the first time a detector is used
with an action set, on the frames of ``CalibrationClip``, and kept in ``latency_cache_dir()``
(``$XDG_CACHE_HOME/flowdet/latency``, by default ``~/.cache/flowdet/latency``), one JSON file per calibration.

A file is reused only when everything it was timed with is unchanged (``calibration_content``): the detector's
digest, the actions with ours and with theirs, the clip, our network's weights, the device, the machine (CPU,
core count, Python, torch, onnxruntime, OpenCV) and flowdet's version. The cache folder is flowdet's own (it
holds flowdet's manifest); one of that name without it is refused, never written into, and nothing is ever
written beside a user's model.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from importlib import metadata
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from flowdet_plugin.common.atomic import atomic_write_json
from flowdet_plugin.common.file_digest import file_digest
from flowdet_plugin.common.machine import StealMeter, machine_info
from flowdet_plugin.detectors.user import DetectorRef, detector_digest, parse_detector_ref
from flowdet_plugin.export.staging import package_version, resumable_output_dir
from flowdet_plugin.selection.action_sets import ODN_NETWORK, action_set, with_detector
from flowdet_plugin.selection.config import DEFAULT_RUN_V, Action
from flowdet_plugin.selection.operating_point import OperatingSetup, Platform, operating_setup

CACHE_COMMAND = "latency-cache"  # the manifest's command: what made the cache folder
CALIBRATION_METHOD = 1  # raised whenever what is timed, or how, changes: every cached ratio is then timed again


class CalibrationClip(BaseModel):
    """The frames a user's detector is timed on: held-out ``stop_and_go`` (a moving, braking and stopped ego), the
    seed and clip of ``benchmarks/bench_latency_profile.py``, long enough for a stable median per action."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    scenario: str = "stop_and_go"
    seed: int = 5
    frames: int = Field(30, gt=3)
    warmup: int = Field(3, ge=0, description="first frames run but not timed")


def latency_cache_dir() -> Path:
    """Where calibrated cost ratios are kept: ``$XDG_CACHE_HOME/flowdet/latency`` (default ``~/.cache``)."""
    root = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(root).expanduser() / "flowdet" / "latency"


def _versions() -> dict[str, str | None]:
    found = {}
    for name in ("onnxruntime", "opencv-python-headless", "opencv-python"):
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = None
    return found


def calibration_content(
    ref: DetectorRef, ours: list[Action], *, device: str, clip: CalibrationClip = CalibrationClip()
) -> dict:
    """Everything a calibration depends on, as JSON data (its key is the SHA-256 of it)."""
    from flowdet_plugin.detectors.model import weights_path

    machine = {k: v for k, v in machine_info().items() if k != "torch_threads"}  # a worker's caps time the same
    return {
        "method": CALIBRATION_METHOD,
        "detector": detector_digest(ref),
        "ours": [a.model_dump(mode="json") for a in ours],
        "theirs": [a.model_dump(mode="json") for a in with_detector(ours, "user")],
        "clip": clip.model_dump(),
        "our_weights": file_digest(weights_path(ODN_NETWORK)),
        "device": device,
        "machine": {**machine, **_versions()},
        "flowdet": package_version(),
    }


def calibrated_ratios(
    ref: DetectorRef,
    ours: list[Action],
    *,
    device: str | None = None,
    cache_dir: Path | None = None,
    clip: CalibrationClip = CalibrationClip(),
) -> dict[str, float]:
    """Per action of ``ours`` that runs ODN's network: its cycle with ``ref``'s detector over its cycle with ours
    on this machine, from the cache when it holds this calibration, else timed now (and cached)."""
    from flowdet_plugin.detectors.model import default_device

    if not any(a.detector == ODN_NETWORK for a in ours):
        return {}
    device = device or default_device()
    content = calibration_content(ref, ours, device=device, clip=clip)
    key = hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()[:16]
    folder = Path(cache_dir) if cache_dir is not None else latency_cache_dir()
    path = folder / f"{key}.json"
    cached = _read(path)
    if cached is not None and cached.get("content") == content:
        return cached["ratios"]
    record = _calibrate(ref, ours, content, device=device, clip=clip, where=path)
    atomic_write_json(resumable_output_dir(folder, CACHE_COMMAND) / path.name, record)
    return record["ratios"]


def _read(path: Path) -> dict | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _calibrate(
    ref: DetectorRef, ours: list[Action], content: dict, *, device: str, clip: CalibrationClip, where: Path
) -> dict:
    from flowdet_plugin.perception.detector_costs import cost_ratios
    from flowdet_plugin.perception.step import action_runners
    from flowdet_plugin.sources.clip import SimulatedClip
    from scenarios.catalogue import load_scenario

    theirs = with_detector(ours, ref.spelled)
    action_runners(theirs, 0.5, device)  # one that cannot load, or not at an action's size, fails before the clip
    print(
        f"flowdet: timing {ref.shown} against our detector on {clip.frames} frames of {clip.scenario} seed "
        f"{clip.seed} (first use on this machine; kept in {where})",
        file=sys.stderr,
    )
    frames = list(SimulatedClip(load_scenario(clip.scenario), seed=clip.seed, frames=clip.frames))
    steal = StealMeter()
    ratios, stats = cost_ratios(ours, theirs, frames, warmup=clip.warmup, device=device)
    shown = ", ".join(f"{name} {r:.2f}x" for name, r in ratios.items())
    print(f"flowdet: {ref.shown} costs {shown} ours (the cycle with it over the cycle with ours)", file=sys.stderr)
    return {
        "content": content,
        "ratios": ratios,
        "timings": stats,
        "cpu_stolen_fraction": steal.fraction(),
        "timed_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


DetectorCost = Literal["measured", "ours"]


def detector_setup(
    fps: float,
    *,
    detector: str | None,
    V: float = DEFAULT_RUN_V,
    platform_scale: float | None = None,
    platform: Platform = "measured-here",
    actions: str | list[Action] = "paper",
    device: str | None = None,
    detector_cost: DetectorCost = "measured",
) -> tuple[OperatingSetup, dict | None]:
    """``operating_setup`` (the same arguments) with ``detector`` (a user's detector reference; None: ours) in place
    of ODN's network, each action's cost calibrated for it (``detector_cost`` ``measured``), or ours kept
    (``ours``: the same latencies, so a comparison with ours isolates what the boxes change); and what a run
    records of it (None without one): the reference, its digest and the cost ratios."""
    if detector is None:
        setup = operating_setup(fps, V=V, platform_scale=platform_scale, platform=platform, actions=actions)
        return setup, None
    ref = parse_detector_ref(detector)
    ours = action_set(actions) if isinstance(actions, str) else list(actions)
    ratios = calibrated_ratios(ref, ours, device=device) if detector_cost == "measured" else {}
    setup = operating_setup(
        fps,
        V=V,
        platform_scale=platform_scale,
        platform=platform,
        actions=with_detector(ours, ref.spelled),
        cost_ratios=ratios,
    )
    return setup, {"detector": ref.spelled, "digest": detector_digest(ref), "cost_ratios": ratios}
