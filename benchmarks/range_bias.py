"""Calibration of the monocular range (``closedloop/measurements.py``): how far a ground-truth box's bottom edge,
cast onto the road, lies behind the vehicle's rear face, by range.

Renders the approach of the shipped AEB suite's CCRs cases (the suite's camera, other seeds than its own) and,
for every frame, compares the raw ground-plane position of the target's visible box (no correction) with its true rear
face. Fits bias = rear_offset_m + bottom_bias_px r^2 / (f_y h) by least squares: the first term is the
contact line behind the rear face, the second a constant bottom-edge offset in pixels. Prints the table per
10 m and the two values (the defaults of ``MeasurementNoise``).

    python benchmarks/range_bias.py
"""

from __future__ import annotations

import argparse

import numpy as np

from flowdet_plugin.closedloop.geometry import box_ranges
from flowdet_plugin.protocols.cases import expand
from flowdet_plugin.protocols.suite import load_suite
from flowdet_plugin.sources.clip import SimulatedClip

EGO_LENGTH = 5.0  # [m]


def samples(case_names: list[str], *, seed: int) -> list[tuple[float, float, float, float]]:
    """(true rear-face distance [m], raw bias [m], f_y [px], camera height [m]) of every frame's target box."""
    cases = {c.name: c for c in expand(load_suite("euro_ncap_aeb"))}
    out = []
    for name in case_names:
        spec = cases[name].scenario
        for frame in SimulatedClip(spec, seed=seed, frames=int(spec.duration * spec.camera.fps) - 1):
            heading = np.array([np.cos(frame.ego.yaw), np.sin(frame.ego.yaw)])
            for obj in frame.objects:
                if obj.visible_box is None or obj.ignore:
                    continue
                offset = np.array(obj.box3d.center[:2]) - np.array([frame.ego.x, frame.ego.y])
                if abs(offset @ np.array([-heading[1], heading[0]])) > 1.5:
                    continue  # not the target ahead in the lane
                true = float(offset @ heading) - obj.box3d.size[0] / 2 - EGO_LENGTH / 2
                (where,) = box_ranges(frame.camera, frame.ego, np.array([obj.visible_box]))
                if where is None or true <= 0.5:
                    continue
                raw = where.forward - EGO_LENGTH / 2
                out.append((true, raw - true, frame.camera.fy, float(frame.camera.camera_to_world[2, 3])))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", default=["CCRs_50kmh_o100", "CCRs_80kmh_o100"])
    parser.add_argument(
        "--seeds", type=int, nargs="+", default=[7, 8, 9], help="not the suites' own seed (1): calibrated apart"
    )
    args = parser.parse_args()
    data = np.array([s for seed in args.seeds for s in samples(args.cases, seed=seed)])
    r, bias, fy, height = data.T
    design = np.column_stack([np.ones_like(r), r * r / (fy * height)])
    (offset_m, bias_px), *_ = np.linalg.lstsq(design, bias, rcond=None)
    print("| true distance [m] | frames | mean bias [m] | after the fit's correction [m] |")
    print("|---|---|---|---|")
    residual = bias - design @ np.array([offset_m, bias_px])
    for low in range(0, int(r.max()) + 10, 10):
        mine = (r >= low) & (r < low + 10)
        if mine.any():
            print(f"| {low}-{low + 10} | {mine.sum()} | {bias[mine].mean():.2f} | {residual[mine].mean():+.2f} |")
    print(f"rear_offset_m = {offset_m:.2f}, bottom_bias_px = {bias_px:.2f} ({len(r)} frames)")


if __name__ == "__main__":
    main()
