"""What a detection of the lead is worth to the driving function, per action: range, then freshness.

The function (ACC, AEB) needs two things of perception, and which one counts depends on the road:

- **range**: it must see a stopped vehicle early enough to warn and brake. The need is
  d = v * LOOKAHEAD_S + MARGIN_M [m] at the current speed v [m/s]: the function warns at a time to
  collision of 2.6 s (``closedloop/reference.py``) and a box-based track needs about 2 s of results to
  settle (confirmation ticks, the Kalman filter's rate), so it must see the vehicle some 4.5 s before it
  reaches it. With a tracked lead the need is to range the lead well, d = GAP_FACTOR * (gap +
  MARGIN_M), no farther than the first need (nothing beyond the lead can be seen): the box-based
  range's error grows with the square of the distance over the box's size in pixels, so a lead is
  ranged well only well inside an action's detection range. An action that sees a stationary car to
  range(a) [m] covers sees(a) = min(1, range(a) / d).
- **freshness**, when a lead closes in: a result that arrives h [s] after its capture leaves
  fresh(a) = 1 - h / TTC of the time to collision TTC = gap / closing speed [s], the closing speed at
  most the ego's own (every vehicle ahead drives the ego's way, as the AEB assumes).

The urgency u = min(1, URGENT_TTC_S / TTC) (0 without a closing lead) weighs them:
value(a) = LEAD_VALUE * sees(a) * ((1 - u) + u * fresh(a)), in the utility's unit (matches, P(a)):
a result that does not see the lead is worth nothing however fresh, so the rule buys range when the
road is clear and, when something closes in, the fastest action that still sees it. Everything it
reads is the function's own state (ego speed, its tracked lead) and calibrated constants; nothing of
the ground truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from pydantic import BaseModel, ConfigDict, Field


@dataclass(frozen=True)
class FunctionContext:
    """The driving function's state before a decision: ego speed [m/s], the tracked lead's gap [m] (None: no
    lead) and closing speed [m/s] (> 0: closing in)."""

    ego_speed_mps: float = 0.0
    lead_gap_m: float | None = None
    closing_mps: float = 0.0


@dataclass(frozen=True)
class Need:
    """What the function needs now: urgency u in [0, 1], the distance to see [m], the time to collision [s]."""

    urgency: float
    distance_m: float
    ttc_s: float


class FunctionValue(BaseModel):
    """The value of the lead's detection (module docstring); every constant a field, validated."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)
    lead_value: float = Field(1.0, ge=0.0, description="what seeing the lead is worth [matches, P's unit]")
    lookahead_s: float = Field(
        4.5, gt=0.0, description="how long before reaching a stopped vehicle the function must see it [s]"
    )
    margin_m: float = Field(10.0, ge=0.0, description="distance added to the need [m]")
    gap_factor: float = Field(
        1.5, ge=1.0, description="a tracked lead is ranged well inside this fraction of an action's range (1 / it)"
    )
    urgent_ttc_s: float = Field(4.0, gt=0.0, description="time to collision at which latency is all that counts [s]")

    NEED_FLOPS: ClassVar[int] = 11  # d (2), the gap's need (3), the closing cap (1), TTC (1), u (2), 1 - u (1), a test
    VALUE_FLOPS: ClassVar[int] = 7  # per action: range / d, min, h / TTC, 1 - it, u x it, + (1 - u), x sees

    def need(self, context: FunctionContext) -> Need:
        """The urgency, the distance the function needs to see [m] and the time to collision [s] (inf: none)."""
        v = max(context.ego_speed_mps, 0.0)
        distance = v * self.lookahead_s + self.margin_m
        ttc = math.inf
        if context.lead_gap_m is not None:
            distance = min(distance, self.gap_factor * (max(context.lead_gap_m, 0.0) + self.margin_m))
            closing = min(context.closing_mps, v)
            if closing > 0.1:
                ttc = max(context.lead_gap_m, 0.0) / closing
        urgency = 0.0 if math.isinf(ttc) else min(1.0, self.urgent_ttc_s / max(ttc, 1e-6))
        return Need(urgency, distance, ttc)

    def value(self, need: Need, range_m: float, horizon_s: float) -> float:
        """The value of a result of an action that sees ``range_m`` [m], used ``horizon_s`` [s] after capture."""
        sees = min(1.0, range_m / need.distance_m)
        if math.isinf(need.ttc_s):
            fresh = 1.0
        else:  # no time left (the lead at the bumper): no result is fresh enough
            fresh = max(0.0, 1.0 - horizon_s / need.ttc_s) if need.ttc_s > 0.0 else 0.0
        return self.lead_value * sees * ((1.0 - need.urgency) + need.urgency * fresh)
