"""How far ahead a detector finds a stationary car on a clear road: detection rate against distance.

The probe: an empty three-lane road, the ego at ``APPROACH_SPEED`` in the middle lane, a stationary
car straight ahead from ``START_GAP`` to ``END_GAP``; the ego drives at it, every frame is
detected at the operating threshold ``c_th``. A frame counts as a detection when a box of score
>= ``c_th`` overlaps the car's ground-truth (amodal) box with IoU >= 0.5. Each held-out seed
(< 10000) varies lighting, exposure, noise and motion blur as training does (``training/data.py``).

Per distance bin (``BIN_M`` wide) the share of frames detected over all seeds; per seed the distance
at which the car is first detected and the distance from which it stays detected to the end.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from flowdet_plugin.detectors.model import GridModel
from flowdet_plugin.scoring.matching import iou_matrix
from flowdet_plugin.sources.clip import SimulatedClip
from flowdet_plugin.training.data import varied_spec
from scenarios.seeds import EVAL_SEED_MAX
from scenarios.spec import ScenarioSpec

APPROACH_SPEED = 80 / 3.6  # [m/s] the ego's speed: Euro NCAP's fastest CCRs test
START_GAP = 200.0  # [m] bumper to bumper at t = 0
END_GAP = 8.0  # [m] the probe ends here
BIN_M = 10.0  # [m] width of a distance bin
MATCH_IOU = 0.5


class RangeCurve(BaseModel):
    """A detector's range probe: bins ``[lo, hi)`` [m] with their detection rate, and per seed the
    first-detection and held-from distances [m] (None: never detected)."""

    model_config = ConfigDict(frozen=True)
    detector: str
    c_th: float
    seeds: tuple[int, ...]
    bins: tuple[tuple[float, float, float, int], ...] = Field(description="(lo, hi, rate, frames) per bin")
    first_detected_m: tuple[float | None, ...]
    held_from_m: tuple[float | None, ...]

    def median_first_detected_m(self) -> float | None:
        """Median first-detection distance over the seeds [m]; None unless every seed detects the car."""
        found = [d for d in self.first_detected_m if d is not None]
        return float(np.median(found)) if len(found) == len(self.seeds) else None

    def range_at_rate(self, rate: float = 0.9) -> float:
        """The farthest distance [m] up to which every bin is detected at ``rate`` or more (0: none)."""
        reach = 0.0
        for lo, hi, r, n in sorted(self.bins):
            if n and r < rate:
                break
            reach = hi
        return reach


def probe_spec(seed: int) -> ScenarioSpec:
    """The probe scene for ``seed``: empty road, stationary car ``START_GAP`` ahead, appearance varied."""
    spec = ScenarioSpec.model_validate(
        {
            "name": "range_probe",
            "description": "a stationary car straight ahead on an empty road, closed on at 80 km/h",
            "road": {"lanes_count": 3, "vehicles_count": 0},
            "traffic": {"recycle": False},
            "ego": {
                "lane_id": 1,
                "initial_speed": APPROACH_SPEED,
                "profile": [{"speed": APPROACH_SPEED, "duration": 60.0}],
                "loop": False,
            },
            "lead": {"gap": START_GAP, "initial_speed": 0.0, "profile": [{"speed": 0.0, "duration": 60.0}]},
        }
    )
    return varied_spec(spec, seed)


def probe_frames(spec: ScenarioSpec) -> int:
    """Ticks from ``START_GAP`` to ``END_GAP``."""
    return int((START_GAP - END_GAP) / APPROACH_SPEED * spec.camera.fps)


def detection_ranges(
    detectors: list[GridModel], *, seeds: tuple[int, ...], c_th: float = 0.5, held_out: bool = True
) -> list[RangeCurve]:
    """The range probe of each of ``detectors`` over ``seeds``, every frame rendered once: held-out seeds
    (< 10000) to evaluate, or with ``held_out`` false training seeds (>= 10000) to calibrate what a
    selector expects of an action (``benchmarks/bench_action_ranges.py``)."""
    if held_out and max(seeds) > EVAL_SEED_MAX:
        raise ValueError(f"seeds: the range probe evaluates on held-out seeds < {EVAL_SEED_MAX + 1}, got {max(seeds)}")
    if not held_out and min(seeds) <= EVAL_SEED_MAX:
        raise ValueError(f"seeds: a calibration uses training seeds > {EVAL_SEED_MAX}, got {min(seeds)}")
    runs: list[list[list[tuple[float, bool]]]] = [[] for _ in detectors]  # detector -> seed -> frames
    for seed in seeds:
        spec = probe_spec(seed)
        for run in runs:
            run.append([])
        for frame in SimulatedClip(spec, seed=seed, frames=probe_frames(spec)):
            target = min(frame.objects, key=lambda o: o.distance)
            for detector, run in zip(detectors, runs):
                dets = detector.detect(frame.rgb, c_th)
                ious = iou_matrix(np.asarray([target.amodal_box], np.float64), dets.boxes.reshape(-1, 4))
                run[-1].append((float(target.distance), bool(ious.size and ious.max() >= MATCH_IOU)))
    return [_curve(detector.name, c_th, seeds, run) for detector, run in zip(detectors, runs)]


def _curve(name: str, c_th: float, seeds: tuple[int, ...], per_seed: list[list[tuple[float, bool]]]) -> RangeCurve:
    first = []
    for frames in per_seed:
        found = [d for d, ok in frames if ok]
        first.append(round(max(found), 1) if found else None)
    return RangeCurve(
        detector=name,
        c_th=c_th,
        seeds=tuple(seeds),
        bins=_bins([hit for frames in per_seed for hit in frames]),
        first_detected_m=tuple(first),
        held_from_m=tuple(_held_from(frames) for frames in per_seed),
    )


def _held_from(per_frame: list[tuple[float, bool]]) -> float | None:
    """The farthest distance [m] from which every later (nearer) frame is a detection."""
    reach = None
    for distance, ok in sorted(per_frame):
        if not ok:
            break
        reach = round(distance, 1)
    return reach


def _bins(hits: list[tuple[float, bool]]) -> tuple[tuple[float, float, float, int], ...]:
    top = BIN_M * np.ceil(max(d for d, _ in hits) / BIN_M)
    out = []
    for lo in np.arange(0.0, top, BIN_M):
        inside = [ok for d, ok in hits if lo <= d < lo + BIN_M]
        if inside:
            out.append((float(lo), float(lo + BIN_M), round(float(np.mean(inside)), 3), len(inside)))
    return tuple(out)


def range_summary(curve: RangeCurve) -> str:
    """One line: the median first-detection distance and the distance detected at >= 90 %."""
    first = curve.median_first_detected_m()
    first_text = "not every seed" if first is None else f"{first:.1f} m"
    return (
        f"{curve.detector}: a stationary car ahead is first detected at {first_text} (median over "
        f"{len(curve.seeds)} seeds), detected in >= 90 % of frames up to {curve.range_at_rate(0.9):.0f} m"
    )
