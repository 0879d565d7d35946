"""A protocol suite: a base scenario expanded over a protocol's parameter grid into named cases.

A suite YAML (``scenarios/suites/NAME.yaml``, or a user's file) names the driving function under
test, the base scenario fields every case shares (road, camera, sensor) and its families, each a
grid of test speeds [km/h], overlaps [%] and, by family kind, target speeds, headways and
decelerations:

- ``stationary`` / ``moving`` (CCRs / CCRm): the target straight ahead at ``target_kmh`` (0 for
  stationary), offset to the ego's left by (1 - overlap) x the ego's width; the case starts at the
  gap that gives ``start_ttc_s`` seconds to collision.
- ``braking`` (CCRb): target and ego at the test speed, ``headway_m`` apart; after ``steady_s`` the
  target brakes at ``deceleration`` [m/s^2] to a stop. A ``time_headway_s`` gives the gap instead.
- ``cut_in``: the target, slower, drives in the next lane and changes into the ego's when the ego's
  time-to-collision with it falls to ``lane_change_ttc_s``.
- ``cut_out``: the ego follows a lead at ``lead_kmh`` (at the ACC's time headway); the lead changes
  lane when its own time-to-collision with a stationary car ahead falls to ``lane_change_ttc_s``.

Each case is one ``ScenarioSpec`` on an empty road (no other traffic, as on a test track), named
like ``CCRs_40kmh_o75``, with the scoring rule of its family (``protocols/scoring.py``).
"""

from __future__ import annotations

import fnmatch
import hashlib
from importlib import resources
from pathlib import Path
from typing import Literal, NamedTuple

import yaml
from pydantic import BaseModel, ConfigDict, Field, PositiveFloat, model_validator

from flowdet_plugin.closedloop.actuator import ActuatorConfig
from flowdet_plugin.closedloop.functions import FunctionConfig
from scenarios.spec import CameraSpec, ScenarioSpec, SensorSpec
from scenarios.yaml_model import parse_yaml_model

KMH = 1 / 3.6  # [m/s] per km/h
R152_MAX_KMH = 60.0  # the highest relative speed UN R152 gives an impact-speed limit for [km/h]
EGO_WIDTH = 2.0  # [m] highway-env's vehicle width, the ego's
FamilyKind = Literal["stationary", "moving", "braking", "cut_in", "cut_out"]
Scoring = Literal["ncap_band", "acc", "r152"]


class SuiteError(ValueError):
    """A suite could not be found or is invalid; the message names the file and field."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)

    @model_validator(mode="before")
    @classmethod
    def _no_booleans(cls, data):
        """``true`` / ``false`` where a number or name belongs is a mistake, not 1 / 0."""
        if isinstance(data, dict):
            for name, value in data.items():
                values = value if isinstance(value, (list, tuple)) else [value]
                if name in cls.model_fields and any(isinstance(v, bool) for v in values):
                    raise ValueError(f"{name}: expected a number, got {value!r} (true / false is not one)")
        return data


class FamilySpec(_Strict):
    """One test family: its kind, its grid and how it is scored (module docstring)."""

    name: str = Field(..., pattern=r"^[A-Za-z][A-Za-z0-9]*$", description="e.g. CCRs (the cases' name prefix)")
    kind: FamilyKind
    scoring: Scoring
    ego_kmh: tuple[PositiveFloat, ...] = Field(..., min_length=1, description="test speeds of the ego [km/h]")
    target_kmh: float = Field(0.0, ge=0.0, le=144.0, description="the target's speed [km/h]")
    other_kmh: tuple[float, ...] = Field(
        (), description="cut_in: the cutting-in car's, cut_out: the lead's speed, one per test speed [km/h]"
    )
    overlaps_pct: tuple[float, ...] = Field((100.0,), min_length=1, description="[%] of the ego's width")
    headway_m: tuple[PositiveFloat, ...] = Field((), description="braking: gaps [m]")
    time_headway_s: float | None = Field(None, gt=0.0, description="braking: the gap as a time headway [s] instead")
    deceleration: tuple[PositiveFloat, ...] = Field((), description="braking: the target's deceleration [m/s^2]")
    steady_s: float = Field(2.0, gt=0.0, description="braking: steady driving before the target brakes [s]")
    lane_change_ttc_s: tuple[float, ...] = Field((), description="cut_in / cut_out: one per test speed [s]")
    follow_headway_s: float = Field(
        1.0, gt=0.0, description="cut_out: the ego starts this time gap behind the lead, plus 4 m [s]"
    )
    start_ttc_s: float = Field(4.5, gt=0.0, description="stationary / moving / cut_in: time-to-collision at t = 0 [s]")
    fcw_from_kmh: float | None = Field(
        None, description="test speeds from this up are the protocol's FCW cells (the rest AEB cells)"
    )

    @model_validator(mode="after")
    def _grid(self) -> FamilySpec:
        one_per_speed = {"cut_in": ("lane_change_ttc_s", "other_kmh"), "cut_out": ("lane_change_ttc_s", "other_kmh")}
        for field in one_per_speed.get(self.kind, ()):
            if len(getattr(self, field)) != len(self.ego_kmh):
                raise ValueError(f"{self.name}: {field} needs one value per ego_kmh entry ({len(self.ego_kmh)})")
        if self.kind == "braking":
            if not self.deceleration or (not self.headway_m) == (self.time_headway_s is None):
                raise ValueError(f"{self.name}: braking needs deceleration and one of headway_m, time_headway_s")
        if self.kind in ("stationary", "cut_out") and self.target_kmh != 0:
            raise ValueError(f"{self.name}: a {self.kind} family's target stands (target_kmh 0)")
        targets = self.other_kmh if self.kind == "cut_in" else (self.target_kmh,) * len(self.ego_kmh)
        if self.kind in ("moving", "cut_in") and any(v <= t for v, t in zip(self.ego_kmh, targets)):
            raise ValueError(f"{self.name}: every ego_kmh must exceed the target's speed to close in")
        if any(not 0 < o <= 100 for o in self.overlaps_pct):
            raise ValueError(f"{self.name}: overlaps_pct must lie in (0, 100]")
        if len(set(self.ego_kmh)) != len(self.ego_kmh):
            raise ValueError(f"{self.name}: ego_kmh lists a speed more than once")
        relative = max(v - t for v, t in zip(self.ego_kmh, targets)) if self.kind != "braking" else max(self.ego_kmh)
        if self.scoring == "r152" and relative > R152_MAX_KMH:
            raise ValueError(
                f"{self.name}: UN R152 gives limits up to {R152_MAX_KMH:g} km/h relative, got {relative:g}"
            )
        return self


class SuiteSpec(_Strict):
    """A protocol suite: the function under test, the shared scenario fields and the families."""

    name: str = Field(..., pattern=r"^[A-Za-z0-9_.-]+$")
    protocol: str = Field(..., min_length=1, description="the protocol and version it follows")
    description: str = ""
    function: FunctionConfig
    actuator: ActuatorConfig = Field(default_factory=ActuatorConfig, description="the ego's brake / drive actuator")
    camera: CameraSpec = Field(default_factory=CameraSpec)
    sensor: SensorSpec = Field(default_factory=SensorSpec)
    lanes_count: int = Field(3, ge=2, le=8)
    ego_lane: int = Field(1, ge=0)
    max_duration_s: float = Field(30.0, gt=0.0, description="a case ends by then if its outcome is still open [s]")
    seed: int = Field(1, ge=0)
    families: tuple[FamilySpec, ...] = Field(..., min_length=1)

    @model_validator(mode="after")
    def _lanes(self) -> SuiteSpec:
        if self.ego_lane >= self.lanes_count - 1 and any(f.kind in ("cut_in", "cut_out") for f in self.families):
            raise ValueError("ego_lane: cut-in and cut-out need a lane on the ego's right (ego_lane < lanes_count - 1)")
        names = [f.name for f in self.families]
        if len(set(names)) != len(names):
            raise ValueError(f"families: names must differ, got {names}")
        return self


class ProtocolCase(BaseModel):
    """One case: its name, family, scoring, grid parameters and scenario (target: the vehicle scored against)."""

    model_config = ConfigDict(frozen=True, arbitrary_types_allowed=True)
    name: str
    family: str
    kind: FamilyKind
    scoring: Scoring
    cell: Literal["AEB", "FCW", "ACC", "R152"]
    params: dict
    target: str  # "lead" or "scripted[0]": the vehicle whose impact is scored
    scenario: ScenarioSpec


def select(cases: list[ProtocolCase], patterns: list[str] | None) -> list[ProtocolCase]:
    """The cases whose name matches any of the shell-style ``patterns`` (all when None); an error
    naming a pattern that matches none."""
    if not patterns:
        return cases
    for pattern in patterns:
        if not any(fnmatch.fnmatchcase(c.name, pattern) for c in cases):
            raise SuiteError(
                f"--cases {pattern!r} matches no case; cases are e.g. {', '.join(c.name for c in cases[:3])}"
            )
    return [c for c in cases if any(fnmatch.fnmatchcase(c.name, p) for p in patterns)]


def suite_names() -> list[str]:
    """Names of the suites shipped with the package, sorted."""
    folder = resources.files("scenarios") / "suites"
    return sorted(p.name[: -len(".yaml")] for p in folder.iterdir() if p.name.endswith(".yaml"))


SUITE_SUFFIXES = (".yaml", ".yml", ".json")  # JSON is YAML: a suite may be written in either


class SuiteSource(NamedTuple):
    """A suite as read once: its spec, its file (None: shipped with the package) and the SHA-256 of the bytes read."""

    spec: SuiteSpec
    path: Path | None
    digest: str


def _is_file_ref(name_or_path: str) -> bool:
    return name_or_path.endswith(SUITE_SUFFIXES) or Path(name_or_path).is_file()


def is_suite(name_or_path: str) -> bool:
    """Whether ``name_or_path`` names a shipped suite or a YAML / JSON file holding a mapping with a suite's
    ``families`` or ``protocol`` (in any YAML style; a suite missing one of them is still a suite, whose
    error then names the missing field)."""
    if name_or_path in suite_names():
        return True
    path = Path(name_or_path)
    if not (_is_file_ref(name_or_path) and path.is_file()):
        return False
    try:
        data = yaml.safe_load(path.read_bytes())
    except (yaml.YAMLError, OSError, UnicodeDecodeError):
        return False  # not readable as YAML: it is read as a scenario, whose error names the file
    return isinstance(data, dict) and bool({"families", "protocol"} & set(data))


def read_suite(name_or_path: str) -> SuiteSource:
    """A shipped suite by name, or a user's suite file (YAML or JSON) by path, its bytes read once."""
    if _is_file_ref(name_or_path):
        path = Path(name_or_path)
        if not path.is_file():
            raise SuiteError(f"suite file not found: {path}")
        data = path.read_bytes()
        spec = _parse(data, str(path))
        return SuiteSource(spec, path, hashlib.sha256(data).hexdigest())
    names = suite_names()
    if name_or_path not in names:
        raise SuiteError(f"unknown suite {name_or_path!r}; shipped suites: {', '.join(names)} (or pass a .yaml path)")
    data = (resources.files("scenarios") / "suites" / f"{name_or_path}.yaml").read_bytes()
    return SuiteSource(_parse(data, f"{name_or_path} (suite)"), None, hashlib.sha256(data).hexdigest())


def _parse(data: bytes, source: str) -> SuiteSpec:
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SuiteError(f"suite {source}: not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    return parse_yaml_model(text, source, SuiteSpec, kind="suite", error=SuiteError)


def load_suite(name_or_path: str) -> SuiteSpec:
    """A shipped suite by name, or a user's suite file by path (``read_suite``'s spec)."""
    return read_suite(name_or_path).spec


def check_unchanged(source: SuiteSource) -> None:
    """A ``SuiteError`` when the suite's file no longer holds the bytes ``source`` was read from."""
    if source.path is None:
        return
    try:
        now = hashlib.sha256(source.path.read_bytes()).hexdigest()
    except OSError:
        now = None
    if now != source.digest:
        raise SuiteError(
            f"suite file {source.path} changed during the run: the runs that finished are kept under the content read "
            "at the start; no suite.json, junit.xml or report was written; run again for the new content"
        )
