"""Validated settings of the selection: the actions to choose from and the drift-plus-penalty weights."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, model_validator


class Action(BaseModel):
    """One choice per frame: a detector at an input size, optionally with flow (Hybrid).

    ``service`` is b(a) of Eq. 7 [frames per cycle]; ``performance_weight`` scales the detected
    count in P(a) (Eq. 9: w_p for Hybrid, 1 for ODN).
    """

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)
    name: str = Field(min_length=1)
    detector: str = "tiny"
    input_size: tuple[int, int] | None = Field(
        default=None, description="network input (w, h) [px], multiples of its largest stride; None: as trained"
    )
    ofen: str | None = Field(default=None, description="flow estimator; None = plain ODN")
    variant: str = "paper"
    service: float = Field(gt=0.0, description="b(a), Eq. 7 [frames per cycle]")
    performance_weight: float = Field(default=1.0, gt=0.0, description="w_p for Hybrid, 1 for ODN (Eq. 9)")
    c_th: float | None = Field(
        default=None, gt=0.0, le=1.0, description="confidence threshold of this action; None: the run's c_th"
    )
    match_yield: float = Field(
        default=1.0, gt=0.0, description="ground-truth matches relative to odn's on the same frames (training seeds)"
    )
    expected_precision: float = Field(
        default=1.0, gt=0.0, le=1.0, description="share of its detections that match (training seeds)"
    )
    range_m: float | None = Field(
        default=None,
        gt=0.0,
        description="distance up to which it detects a stationary car ahead in >= 90 % of frames [m] (range probe, "
        "training seeds); what lyapunov_function expects it to see",
    )

    @model_validator(mode="after")
    def _positive_size(self) -> Action:
        if self.input_size is not None and min(self.input_size) <= 0:
            raise ValueError(f"input_size: expected positive (w, h) [px], got {self.input_size}")
        return self


class DppWeights(BaseModel):
    """V and w_fps of Eq. 6-9 (paper defaults: V = 90, w_fps = 30)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)
    V: float = Field(default=90.0, ge=0.0, description="Lyapunov trade-off coefficient")
    w_fps: float = Field(default=30.0, gt=0.0, description="arrivals per second of cycle time (camera fps)")


# The operating point of `flowdet run`, `compare`, `vsweep` and `train-policy` (docs/selection.md, "Choosing the
# operating point"). With the paper's b (3.64 / 2.41), Hybrid overflows while ODN keeps up only if
# Hybrid's cycle costs more than 1.51x ODN's. DIS fast gives 1.79x here (DIS ultrafast 1.59x: a 5%
# window); x24 puts the queue loads a/b at 0.90 (ODN) and 1.09 (Hybrid), the paper's CPU had
# 0.83 and 1.10. V = 2 bounds the backlog near V * dP / da = 5 frames; the paper's V = 90 would put
# it near 250 frames, beyond a 570-frame clip.
DEFAULT_HYBRID_OFEN = "dis_fast"
DEFAULT_PLATFORM_SCALE = 24.0
DEFAULT_RUN_V = 0.1
# V of `lyapunov_timely`, tuned with the scene motion's jitter on training seeds (`scene_motion.py`): its
# utility discounts late results itself, so a larger V does not let the backlog run away.
TIMELY_V = 3.0
# The default rule of `flowdet run`, the closed loop and the wrappers: the paper's. `lyapunov_timely` over the
# `full` set under `latest` wins sAP on the training clips but failed lead_brake on 3 of 10 held-out seeds
# (docs/switching.md, "Actions that differ"), so it is not the default.
DEFAULT_POLICY = "lyapunov"


# V of `lyapunov_function` (its utility is the timely one plus the lead's value, in the same unit).
FUNCTION_V = 3.0


def default_V(policy: str) -> float:
    """V when none is given: ``TIMELY_V`` for lyapunov_timely, ``FUNCTION_V`` for lyapunov_function,
    ``DEFAULT_RUN_V`` for every other rule."""
    return {"lyapunov_timely": TIMELY_V, "lyapunov_function": FUNCTION_V}.get(policy, DEFAULT_RUN_V)


# Ground-truth matches per frame relative to odn's, and precision, on training seeds (stop_and_go 10003,
# cruise 10002; `python benchmarks/bench_action_yields.py`, benchmarks/results/action_yields.md): what
# `lyapunov_timely` expects of each action. Hybrid finds 1.22x ODN's vehicles at precision 0.69.
YIELDS = {
    "odn_320": {"match_yield": 0.814, "expected_precision": 0.988},
    "odn": {"match_yield": 1.0, "expected_precision": 0.954},
    "odn_640": {"match_yield": 1.125, "expected_precision": 0.913},
    "odn_800": {"match_yield": 1.299, "expected_precision": 0.932},
    "hybrid": {"match_yield": 1.222, "expected_precision": 0.693},
    "complex": {"match_yield": 1.273, "expected_precision": 0.941},
}


# How far ahead each action detects a stationary car on a clear road in >= 90 % of frames [m], on training seeds
# 10001-10008 (`python benchmarks/bench_action_ranges.py`, benchmarks/results/action_ranges.md): what
# `lyapunov_function` expects each to see. Hybrid's is its ODN's (the probe's car barely moves in the image, so
# its flow lowers no threshold there).
RANGES_M = {"odn_320": 50.0, "odn": 90.0, "odn_640": 110.0, "odn_800": 140.0, "hybrid": 90.0, "complex": 110.0}
CALIBRATED = {name: {**YIELDS[name], "range_m": RANGES_M[name]} for name in YIELDS}  # every action's calibration


HYBRID_SERVICE, ODN_SERVICE = 3.64, 2.41  # the paper's w1 and w2: b of Hybrid and ODN (Eq. 7) [frames per cycle]
# The paper pair's network input (w, h) [px]: the real-time operating point, 0.75 of the 640x384 camera.
# `tiny` is trained at 640x384 (`odn_640`), but there Hybrid's cycle is only 1.53x ODN's (`hybrid_640`), the ratio
# of the paper's b (3.64 / 2.41 = 1.51), so the two queue loads are equal and the pair has nothing to
# trade (benchmarks/results/latency_profile.md); at 480x288 Hybrid's flow keeps it the slower action.
PAPER_INPUT_SIZE = (480, 288)


def paper_actions(
    w1: float = HYBRID_SERVICE, w2: float = ODN_SERVICE, w_p: float = 1.005, *, ofen: str = DEFAULT_HYBRID_OFEN
) -> list[Action]:
    """The paper's pair: Hybrid (H: b = w1, P = w_p * num) and the real-time ODN (T: b = w2, P = num)."""
    return [
        Action(name="odn", detector="tiny", input_size=PAPER_INPUT_SIZE, service=w2, **CALIBRATED["odn"]),
        Action(
            name="hybrid",
            detector="tiny",
            input_size=PAPER_INPUT_SIZE,
            ofen=ofen,
            service=w1,
            performance_weight=w_p,
            **CALIBRATED["hybrid"],
        ),
    ]


def camera_selection(fps: float, V: float = DEFAULT_RUN_V, actions: list[Action] | None = None) -> SelectionConfig:
    """``actions`` (default: the paper's pair) with camera frames arriving at ``fps`` [frames/s] (a[t] = fps * p[t])."""
    return SelectionConfig(actions=actions or paper_actions(), weights=DppWeights(V=V, w_fps=fps))


class SelectionConfig(BaseModel):
    """Actions (any number >= 1, names unique) and weights."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    actions: list[Action] = Field(default_factory=paper_actions, min_length=1)
    weights: DppWeights = Field(default_factory=DppWeights)

    def with_V(self, V: float) -> SelectionConfig:
        """The same actions and w_fps at another V."""
        return self.model_copy(update={"weights": self.weights.model_copy(update={"V": V})})

    @model_validator(mode="after")
    def _unique_names(self) -> SelectionConfig:
        names = [a.name for a in self.actions]
        if len(set(names)) != len(names):
            raise ValueError(f"actions: names must be unique, got {names}")
        return self
