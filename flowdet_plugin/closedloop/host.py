"""The function under test in the loop: what it is given each tick, what its answer becomes, and its cost.

``FunctionHost.step`` takes the results that arrived by the tick (each a capture time and its
``DetectedObject`` list), feeds them to the reference tracker (always: the run records its estimate, and a
policy that asks what the function tracks reads it), gives the function the tracks or the detections as
its ``level`` asks, checks the answer (``contract.as_command``) and times the call (reported, never
scored). A request of None is the driver's: holding the set speed through a first-order lag of
``DRIVER_TAU_S``, within the driver's comfort limits. An exception from the function, or an answer the
contract does not allow, is a ``FunctionError`` with a one-line reason.
"""

from __future__ import annotations

import time

from flowdet_plugin.closedloop.contract import (
    Command,
    DetectedObject,
    EgoMotion,
    FunctionError,
    FunctionSpec,
    as_command,
)
from flowdet_plugin.closedloop.tracking import Tracker, TrackerConfig, nearest_in_path

DRIVER_TAU_S = 0.6  # [s] the driver's speed-keeping lag (highway-env's own speed loop)
DRIVER_LIMITS = (-3.0, 1.5)  # [m/s^2] the driver's comfortable deceleration and acceleration
LANE_HALF_WIDTH = 1.6  # [m] an object this close to the ego's centre line is in its lane (records, policy)
ACTING_TOLERANCE = 0.05  # [m/s^2] a request this far below the driver's is the function acting


def driver_request(speed: float, set_speed: float) -> float:
    """The driver's acceleration [m/s^2] towards ``set_speed`` from ``speed`` [m/s]."""
    low, high = DRIVER_LIMITS
    return min(max((set_speed - speed) / DRIVER_TAU_S, low), high)


class FunctionHost:
    """Runs one driving function tick by tick (module docstring)."""

    def __init__(self, function, *, level: str, spec: FunctionSpec, tracker: TrackerConfig | None = None) -> None:
        self.function, self.level, self.spec = function, level, spec
        self.tracker = Tracker(tracker)
        self.step_ms: list[float] = []  # [ms] each step's wall time
        self.lead: DetectedObject | None = None  # the nearest track in the ego's lane at the last tick
        self._call("reset", 0.0, spec)

    def _call(self, method: str, t: float, *args):
        started = time.perf_counter()
        try:
            return getattr(self.function, method)(*args)
        except Exception as err:  # noqa: BLE001  (the function's own failure fails its case, not the run)
            first = str(err).strip().splitlines()[0] if str(err).strip() else ""
            raise FunctionError(f"{method} at t={t:.3f} s raised {type(err).__name__}: {first}"[:300]) from None
        finally:
            if method == "step":
                self.step_ms.append((time.perf_counter() - started) * 1e3)

    def close(self) -> None:
        """Lets the function free what it holds (an FMU its instance and folder), if it has a ``close``."""
        close = getattr(self.function, "close", None)
        if callable(close):
            close()

    def step(self, t: float, ego: EgoMotion, arrived: list[tuple[float, list[DetectedObject]]]) -> Command:
        """The function's command at tick ``t`` [s], given the ego and the results that arrived by then."""
        self.tracker.ego_tick(t, ego.speed)
        for t_capture, detections in sorted(arrived, key=lambda result: result[0]):
            self.tracker.update(t_capture, detections)
        tracks = self.tracker.tracks(t, ego_acceleration=ego.acceleration)
        self.lead = nearest_in_path(tracks, half_width=LANE_HALF_WIDTH)
        if self.level == "tracks":
            objects = tracks
        else:
            objects = [o for _, detections in arrived for o in detections]
        return as_command(self._call("step", t, t, ego, objects), t=t)
