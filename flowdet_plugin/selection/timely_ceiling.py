"""The timely ceiling: the most ground-truth vehicles any per-frame schedule of the actions finds *timely*.

A result is scored against the frame at which it becomes available (docs/design.md §4.3), and when that is
depends on the backlog the earlier choices left: so unlike the capture-time optimum
(``offline_optimum.py``, a knapsack) this is a dynamic program over frames and the scheduler's state
(``fifo``: the pipelined processor's wait [frames], how long a frame captured now waits before it
starts; ``latest``: the processor's lag [frames], a frame being taken only when it is below 1). The
paper's Q does not time results (``schedulers.py``), so it is not part of the state. Knowing the
ground truth, per frame i and action a the caller gives ``found(i, a, j)``: the vehicles of frame j
that action a's result on frame i finds. Under a compute profile the caller's cycles take each
frame's slowdown at its capture, where a run takes it at the frame's start: the bound is then one
for that approximation of the platform.

The state is continuous, so it is cut into bins of ``bin_frames``. Two numbers come out:

- ``upper``: every real trajectory stays inside a chain of bins, and each step is credited with the
  best it could find anywhere in its bin (the result's availability spans at most two frames over
  one bin) and moves on to the best bin its interval reaches. No schedule finds more: a bound.
- ``achieved``: a real schedule, rolled out with the exact scheduler (``schedulers.py``) and
  choosing per frame the action that maximises what it finds plus the bound's value of where it
  leads. Some schedule finds this much: the optimum lies in [achieved, upper] (``gap``).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from flowdet_plugin.common.frame_time import TIME_TOLERANCE_S, first_frame_at
from flowdet_plugin.selection.schedulers import make_scheduler

Found = Callable[[int, int, int], int]  # (frame i, action a, frame j) -> vehicles of frame j found
# A result available after the clip's last frame meets no frame and finds nothing (as in timely scoring).


@dataclass(frozen=True, kw_only=True)
class TimelyCeiling:
    """The bound, a schedule that reaches ``achieved``, and the bin width [frames] of the state."""

    upper: float
    achieved: float
    schedule: tuple[int | None, ...]  # per frame: the action index, None where the scheduler skipped it
    bin_frames: float

    @property
    def gap(self) -> float:
        """How far the real schedule may lie below the bound: upper - achieved."""
        return self.upper - self.achieved

    def to_record(self) -> dict:
        """The bound, the achieved count and the gap (3 decimals) and the bin width, as a record."""
        return {
            "upper": round(self.upper, 3),
            "achieved": round(self.achieved, 3),
            "gap": round(self.gap, 3),
            "bin_frames": self.bin_frames,
        }


def _frames_at(times: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``first_frame_at`` for an array of moments [s]; ``times.size`` where a moment is after the last frame."""
    return np.searchsorted(times, t - TIME_TOLERANCE_S)


def _found_at(found: Found, i: int, a: int, j_lo: np.ndarray, j_hi: np.ndarray, frames: int) -> np.ndarray:
    """max(found(i, a, j_lo), found(i, a, j_hi)) per bin, asking ``found`` once per distinct frame (0 at
    ``frames``: after the clip's end)."""
    js = np.unique(np.concatenate([j_lo, j_hi]))
    values = np.array([found(i, a, int(j)) if j < frames else 0 for j in js], np.float64)
    return np.maximum(values[np.searchsorted(js, j_lo)], values[np.searchsorted(js, j_hi)])


def _occupancy(cycles: np.ndarray, services: np.ndarray, scheduler: str) -> np.ndarray:
    """[s] per frame and action: how long the processor is closed to the next frame after this one starts."""
    return cycles / services[None, :] if scheduler == "fifo" else cycles


def _state_limits(cycles: np.ndarray, services: np.ndarray, scheduler: str, fps: float) -> np.ndarray:
    """The largest state [frames] reachable at each frame (frame 0 starts at 0)."""
    grow = _occupancy(cycles, services, scheduler) * fps - 1.0
    most = np.zeros(cycles.shape[0] + 1)
    for i in range(cycles.shape[0]):
        most[i + 1] = max(most[i] + grow[i].max(), 0.0)  # a skip (lag - 1) never exceeds a serve
    return most


def timely_ceiling(
    times: Sequence[float],
    cycles: np.ndarray,
    services: Sequence[float],
    *,
    found: Found,
    scheduler: str,
    w_fps: float,
    fps: float,
    capacity: float | None = None,
    bin_frames: float = 0.05,
) -> TimelyCeiling:
    """The timely ceiling of a clip: ``times`` [s] per frame, ``cycles`` [s] per frame and action (the
    model latency of each action's outcome there), ``services`` b per action; see the module docstring."""
    times = np.asarray(times, np.float64)
    cycles = np.asarray(cycles, np.float64)
    services = np.asarray(services, np.float64)
    n, actions = cycles.shape
    make_scheduler(scheduler, w_fps, fps)  # a bad name fails before the work
    if scheduler == "latest" and not math.isclose(round(1.0 / bin_frames) * bin_frames, 1.0):
        raise ValueError(f"bin_frames: latest needs a bin width that divides one frame, got {bin_frames}")
    most = _state_limits(cycles, services, scheduler, fps)
    occupied = _occupancy(cycles, services, scheduler)
    bins = int(math.floor(most.max() / bin_frames)) + 2
    value = np.zeros((n + 1, bins))  # value[i][k]: the most found from frame i on, starting in bin k
    per_frame = round(1.0 / bin_frames)
    for i in range(n - 1, -1, -1):
        reach = min(int(math.floor(most[i] / bin_frames)) + 1, bins)
        lo = np.arange(reach) * bin_frames
        best = np.full(reach, -np.inf)
        taken = lo < 1.0 - 1e-12 if scheduler == "latest" else np.ones(reach, bool)
        k = np.flatnonzero(taken)
        for a in range(actions):
            p, grow = cycles[i, a], fps * occupied[i, a] - 1.0
            q_lo, q_hi = lo[k], lo[k] + bin_frames
            n_lo, n_hi = np.maximum(q_lo + grow, 0.0), np.maximum(q_hi + grow, 0.0)
            j_lo = _frames_at(times, times[i] + q_lo / fps + p)
            j_hi = _frames_at(times, times[i] + q_hi / fps + p)
            now = _found_at(found, i, a, j_lo, j_hi, n)
            b_lo = np.minimum((n_lo / bin_frames).astype(int), bins - 1)
            b_hi = np.minimum((n_hi / bin_frames).astype(int), bins - 1)
            later = np.maximum(value[i + 1, b_lo], value[i + 1, b_hi])
            best[k] = np.maximum(best[k], now + later)
        skipped = np.flatnonzero(~taken)
        best[skipped] = value[i + 1, skipped - per_frame]
        if scheduler == "latest" and reach >= per_frame:  # a lag within float noise of 1 frame is skipped
            best[per_frame - 1] = max(best[per_frame - 1], value[i + 1, 0])
        value[i, :reach] = best
    upper = float(value[0, 0])
    schedule, achieved = _roll_out(
        times,
        cycles,
        services,
        found=found,
        scheduler=scheduler,
        w_fps=w_fps,
        fps=fps,
        capacity=capacity,
        value=value,
        bin_frames=bin_frames,
    )
    return TimelyCeiling(upper=upper, achieved=achieved, schedule=schedule, bin_frames=bin_frames)


def _state_of(state, t: float, fps: float) -> float:
    """The DP's state [frames] of a scheduler at ``t`` [s]: how long a frame captured then waits to start."""
    return max(state.start_t(t) - t, 0.0) * fps


def _roll_out(times, cycles, services, *, found, scheduler, w_fps, fps, capacity, value, bin_frames):
    """A real schedule guided by the bound's values, and what it finds (exact scheduler arithmetic)."""
    state = make_scheduler(scheduler, w_fps, fps, capacity=capacity)
    bins = value.shape[1]
    schedule, achieved = [], 0.0
    for i, t in enumerate(times):
        if not state.takes(float(t)):
            state.skip(float(t))
            schedule.append(None)
            continue
        options = []
        for a in range(cycles.shape[1]):
            trial = copy.deepcopy(state)
            served = trial.serve(float(t), float(cycles[i, a]), float(services[a]))
            j = first_frame_at(times, served.available_t)
            now = 0 if j is None else found(i, a, j)
            nxt = value[i + 1, min(int(_state_of(trial, float(t) + 1.0 / fps, fps) / bin_frames), bins - 1)]
            options.append((now + nxt, now, a, trial))
        _, now, a, state = max(options, key=lambda o: (o[0], -o[2]))
        schedule.append(a)
        achieved += now
    return tuple(schedule), achieved
