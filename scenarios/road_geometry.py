"""Road surface and lane markings sampled from highway-env's lane network (straight and curved)."""

from __future__ import annotations

import numpy as np
from highway_env.road.lane import LineType, StraightLane

from flowdet_plugin.types import LaneLine, RoadGeometry

CURVED_STEP = 1.0  # [m] arc-length sampling of curved lanes
# small quads: TinyRenderer's cost grows with triangle bounding boxes (25 m -> 52 ms, 4 m -> 43 ms at 640x384)
STRAIGHT_STEP = 3.0  # [m] sampling of straight lanes


def _arc_samples(lane, region: tuple[float, float, float, float]) -> np.ndarray:
    """Arc lengths [m] of ``lane`` to sample, restricted to ``region`` for very long straight lanes."""
    if isinstance(lane, StraightLane):
        xmin, ymin, xmax, ymax = region
        direction = lane.direction
        start = lane.start
        # s range whose points fall in the region's x/y span (the region is a box around the ego).
        s_candidates = []
        for axis, (lo, hi) in enumerate(((xmin, xmax), (ymin, ymax))):
            if abs(direction[axis]) > 1e-9:
                s_candidates.append(
                    sorted(((lo - start[axis]) / direction[axis], (hi - start[axis]) / direction[axis]))
                )
        s_lo = max([0.0] + [c[0] for c in s_candidates])
        s_hi = min([lane.length] + [c[1] for c in s_candidates])
        if s_hi <= s_lo:
            return np.zeros(0)
        n = max(2, int(np.ceil((s_hi - s_lo) / STRAIGHT_STEP)) + 1)
        return np.linspace(s_lo, s_hi, n)
    n = max(2, int(np.ceil(lane.length / CURVED_STEP)) + 1)
    return np.linspace(0.0, lane.length, n)


def _to_world(points: np.ndarray) -> np.ndarray:
    """highway-env (x, y right) to pybullet world (x, y left)."""
    return np.column_stack([points[:, 0], -points[:, 1]])


def extract_road_geometry(network, region: tuple[float, float, float, float]) -> RoadGeometry:
    """Lane strips and painted lines of every lane of ``network`` inside ``region`` (highway-env x/y [m])."""
    strips, lines = [], []
    for _from, tos in network.graph.items():
        for _to, lanes in tos.items():
            for lane in lanes:
                s = _arc_samples(lane, region)
                if s.size < 2:
                    continue
                half = np.array([lane.width_at(si) / 2 for si in s])
                left = np.array([lane.position(si, -h) for si, h in zip(s, half)])
                right = np.array([lane.position(si, h) for si, h in zip(s, half)])
                strips.append((_to_world(left), _to_world(right)))
                for side, edge in ((0, left), (1, right)):
                    kind = lane.line_types[side]
                    if kind in (LineType.STRIPED, LineType.CONTINUOUS, LineType.CONTINUOUS_LINE):
                        lines.append(LaneLine(points=_to_world(edge), dashed=kind == LineType.STRIPED))
    if not strips:
        raise ValueError("the road network has no lane inside the region of interest")
    allpts = np.concatenate([np.concatenate(pair) for pair in strips])
    extent = (
        float(allpts[:, 0].min()),
        float(allpts[:, 1].min()),
        float(allpts[:, 0].max()),
        float(allpts[:, 1].max()),
    )
    return RoadGeometry(lane_strips=tuple(strips), lines=tuple(lines), extent=extent)
