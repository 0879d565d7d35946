"""The sweep YAML: lists of values whose product is the set of runs.

name: small
kind: run            # run (open loop, `flowdet run`) or closed_loop (`flowdet test-scenarios`)
scenarios: [stop_and_go]
seeds: "3:6"         # or a list; held-out seeds only (< 10000); omitted: each scenario's own seed
policies: [odn, hybrid, lyapunov]  # no list may repeat an entry
V: [0.1]
platform_scale: [24]  # optional; default null = follows the camera fps (ODN's load 0.90)
frames: 60           # optional, one value for every run
size: 320x192        # optional camera size (kind run)
fps: 30              # optional camera frame rate instead of the scenario's (both kinds; the duration stays)
schedulers: [fifo, latest]  # optional; default [fifo]
compute: [steady, bursty]  # optional platform compute over time (steady, bursty, throttled); default: each scenario's
platform: paper-cpu  # optional latency profile (default measured-here)
detector: my_model.onnx  # optional: your detector in place of ODN's network (or FILE.py:Class)
function: my_aeb.py:MyAeb  # optional, kind closed_loop: your driving function (or FILE.yaml: docs/functions.md)
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, ValidationInfo, field_validator, model_validator

from flowdet_plugin.common.camera_size import CameraSize
from flowdet_plugin.selection.action_sets import DEFAULT_ACTION_SET, ActionSetName, action_set
from flowdet_plugin.selection.config import DEFAULT_POLICY
from flowdet_plugin.selection.controls import CONTROLS
from flowdet_plugin.selection.operating_point import Platform
from flowdet_plugin.selection.registry import SELECTORS, reads_V
from flowdet_plugin.selection.schedulers import DEFAULT_SCHEDULER, SchedulerName
from scenarios.catalogue import load_scenario
from scenarios.compute import ComputeName
from scenarios.seeds import EVAL_SEED_MAX
from scenarios.yaml_model import parse_yaml_model, read_yaml_text


class SweepSpecError(ValueError):
    """A sweep spec could not be read or is invalid; the message names the file and field."""


class SweepSpec(BaseModel):
    """A validated sweep spec: the value lists whose product is the set of runs (see the module docstring)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    name: str = Field(min_length=1)
    kind: Literal["run", "closed_loop"] = "run"
    scenarios: list[str] = Field(min_length=1)
    seeds: list[int] | None = Field(
        default=None, min_length=1, description="held-out seeds < 10000 (default: each scenario's own)"
    )
    policies: list[str] = Field(
        default_factory=lambda: [DEFAULT_POLICY],
        min_length=1,
        description="policies as in run: a rule (lyapunov, lyapunov_timely, ...) or an action of the set alone",
    )
    V: list[float | None] = Field(
        default_factory=lambda: [None],
        min_length=1,
        description="null: each policy's default V; a policy V does not change (an action alone, odn_uniform) runs "
        "once, with V null",
    )
    platform_scale: list[float | None] = Field(
        default_factory=lambda: [None], min_length=1, description="null: follows the camera fps"
    )
    frames: int | None = Field(default=None, gt=0, description="frames per run (default: each scenario's duration)")
    size: CameraSize | None = None
    fps: float | None = Field(
        default=None, gt=0.0, le=120.0, description="camera frames per second instead of the scenario's"
    )
    schedulers: list[SchedulerName] = Field(default_factory=lambda: [DEFAULT_SCHEDULER], min_length=1)
    compute: list[ComputeName | None] = Field(
        default_factory=lambda: [None], min_length=1, description="null: each scenario's compute section"
    )
    platform: Platform = "measured-here"
    actions: ActionSetName = Field(default=DEFAULT_ACTION_SET, description="action set: paper, sizes or full")
    detector: str | None = Field(
        default=None,
        description="a user's detector in place of ODN's network in every run (a .onnx model, FILE.py:Class "
        "or package.module:Class; a relative file is taken from the spec's folder); its digest is in each run's key",
    )
    function: str | None = Field(
        default=None,
        description="kind closed_loop: the driving function in every run (FILE.py:Class, package.module:Class or a "
        "FILE.yaml with a function mapping: docs/functions.md; a relative file is taken from the spec's folder); "
        "its code's digest is in each run's key. Default: the reference ACC",
    )
    _seeds: dict[str, list[int]] = PrivateAttr(default_factory=dict)  # scenario -> its seeds, once validated

    @field_validator("scenarios", mode="before")
    @classmethod
    def _paths_from_spec_folder(cls, value, info: ValidationInfo):
        """A relative scenario path in a spec file is taken from the spec's folder, not the working directory."""
        base = (info.context or {}).get("base")
        if base is None or not isinstance(value, list):
            return value
        return [
            str(Path(base) / v)
            if isinstance(v, str) and v.endswith((".yaml", ".yml")) and not Path(v).is_absolute()
            else v
            for v in value
        ]

    @field_validator("detector")
    @classmethod
    def _detector_ref(cls, value: str | None, info: ValidationInfo) -> str | None:
        """A user's detector as its reference spells it, a relative file taken from the spec's folder."""
        if value is None:
            return None
        from flowdet_plugin.detectors.user import parse_detector_ref  # loads torch: only when a detector is given

        base = (info.context or {}).get("base")
        file, sep, name = (value, "", "") if value.endswith(".onnx") or ":" not in value else value.rpartition(":")
        if base is not None and file.endswith((".onnx", ".py")) and not Path(file).expanduser().is_absolute():
            value = f"{Path(base) / file}{sep}{name}"
        return parse_detector_ref(value, argument=None).spelled

    @field_validator("function")
    @classmethod
    def _function_ref(cls, value: str | None, info: ValidationInfo) -> str | None:
        """A function's file, taken from the spec's folder when relative."""
        base = (info.context or {}).get("base")
        if value is None or base is None:
            return value
        file, sep, name = value.rpartition(":") if not value.endswith((".yaml", ".yml")) else (value, "", "")
        if file.endswith((".py", ".yaml", ".yml")) and not Path(file).is_absolute():
            return f"{Path(base) / file}{sep}{name}"
        return value

    @field_validator("seeds", mode="before")
    @classmethod
    def _seed_range(cls, value):
        if isinstance(value, str):
            try:
                lo, hi = (int(v) for v in value.split(":"))
            except ValueError:
                raise ValueError(f"expected a list or 'START:STOP', got {value!r}") from None
            return list(range(lo, hi))
        return value

    @field_validator("scenarios", "seeds", "policies", "V", "platform_scale", "schedulers", "compute")
    @classmethod
    def _no_duplicates(cls, value: list | None) -> list | None:
        """A grid axis that repeats an entry would run one configuration twice and count it twice."""
        repeated = [v for i, v in enumerate(value or []) if v in value[:i]]
        if repeated:
            raise ValueError(f"{repeated[0]!r} is listed more than once; list each entry once")
        return value

    @model_validator(mode="after")
    def _check(self) -> SweepSpec:
        for name in self.scenarios:
            spec = load_scenario(name)  # raises ScenarioError naming the file
            if self.kind == "closed_loop" and spec.criteria is None:
                raise ValueError(f"scenarios: {name!r} has no criteria section; kind closed_loop needs one")
            self._seeds[name] = [spec.seed] if self.seeds is None else self.seeds
        bad = sorted({s for seeds in self._seeds.values() for s in seeds if not 0 <= s <= EVAL_SEED_MAX})
        if bad:
            raise ValueError(
                f"seeds: sweeps evaluate on held-out seeds 0..{EVAL_SEED_MAX} (docs/design.md §3), got {bad}"
            )
        known = (*SELECTORS, *(a.name for a in action_set(self.actions)), *CONTROLS)
        unknown = [p for p in self.policies if p not in known]
        if unknown:
            raise ValueError(f"policies: unknown {unknown}; with actions {self.actions} choose from {', '.join(known)}")
        controls = [p for p in self.policies if p in CONTROLS]
        if controls and self.kind != "closed_loop":
            raise ValueError(f"policies: the controls {controls} run in closed-loop sweeps (kind closed_loop) only")
        if any(v is not None and v < 0 for v in self.V) or any(s is not None and s <= 0 for s in self.platform_scale):
            raise ValueError("V must be >= 0 and platform_scale > 0")
        if self.kind == "closed_loop" and self.size is not None:
            raise ValueError("size: closed-loop runs use the scenario's own camera")
        if self.kind != "closed_loop" and self.function is not None:
            raise ValueError("function: a driving function runs in closed-loop sweeps (kind closed_loop) only")
        return self

    def detector_fields(self) -> dict:
        """What each task carries of the user's detector: its digest (``detector``, in the run key) and, outside the
        key, where it lies (``locations``); ``{"detector": None}`` without one."""
        if self.detector is None:
            return {"detector": None}
        from flowdet_plugin.detectors.user import keyed_detector

        digest, location = keyed_detector(self.detector)
        return {"detector": digest, "locations": {"detector": location}}

    def function_fields(self) -> dict:
        """What each closed-loop task carries of the driving function: its configuration with its code's digest
        (``function``, in the run key) and, outside the key, where its file lies; ``{}`` for the reference."""
        if self.function is None:
            return {}
        from flowdet_plugin.closedloop.functions import FUNCTION, function_from_ref

        config, location = function_from_ref(self.function, where=f"function {self.function}")
        return {"function": FUNCTION.dump_python(config, mode="json"), "locations": {"function": location}}

    def tasks(self) -> list[dict]:
        """The parameters of every run, in a stable order."""
        detector, function = self.detector_fields(), self.function_fields()
        locations = {**detector.pop("locations", {}), **function.pop("locations", {})}
        extra = {**detector, **function, **({"locations": locations} if locations else {})}
        axes = (
            (sc, p, sch, v, ps, compute)
            for sc, p, sch in itertools.product(self.scenarios, self.policies, self.schedulers)
            for v in (self.V if reads_V(p) else [None])  # V changes nothing of a fixed action: one run, not one per V
            for ps, compute in itertools.product(self.platform_scale, self.compute)
        )
        grid = ((*axis, seed) for axis in axes for seed in self._seeds[axis[0]])
        return [
            {
                "kind": self.kind,
                "scenario": sc,
                "policy": p,
                "scheduler": sch,
                "platform": self.platform,
                "actions": self.actions,
                "V": v,
                "platform_scale": ps,
                "seed": seed,
                "frames": self.frames,
                "size": self.size,
                "fps": self.fps,
                "compute": compute,
                **extra,
            }
            for sc, p, sch, v, ps, compute, seed in grid
        ]


def load_sweep_spec(path: str | Path) -> SweepSpec:
    """The sweep spec in the YAML file ``path``; relative scenario paths are taken from its folder."""
    path = Path(path)
    if not path.is_file():
        raise SweepSpecError(f"sweep spec {path}: no such file")
    return parse_yaml_model(
        read_yaml_text(path, "sweep spec", SweepSpecError),
        str(path),
        SweepSpec,
        kind="sweep spec",
        error=SweepSpecError,
        context={"base": path.parent},
    )
