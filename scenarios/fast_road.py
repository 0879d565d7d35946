"""highway-env's road with two exact shortcuts: lane coordinates computed once per act, and collision checks
only for pairs that can touch.

**Neighbour search.** Every IDM/MOBIL driver asks ``Road.neighbour_vehicles`` for its leader and follower in its own and
the adjacent lanes, and each call projects every vehicle on the road onto the lane: with 40
vehicles that is ~2,300 projections a tick, a quarter of the simulation's time. While the road
decides its actions (``act``) nobody moves, so a vehicle's longitudinal coordinate on a lane (and
whether it is on that lane) is the same in every call: here it is computed once and kept until
``act`` returns. The search itself is highway-env's (same order, same comparisons), so the same
leader and follower come back and the world is the same, bit for bit (tests/scenarios/test_fast_road.py).
Roads that search connected lanes too (``neighbour_vehicles_connected_lanes``) use highway-env's own.

**Collisions.** ``Road.step`` checks every pair of vehicles (``handle_collisions``), and each check
starts with a distance test that almost every pair fails (farther apart than half their diagonals
plus a step's travel). Here that test is done for all pairs at once in numpy, with a margin of
``PAIR_MARGIN``, and highway-env's own check runs, in highway-env's order, for the pairs left: the
pairs dropped are ones its own test would have dropped, so crashes and impacts are the same.
"""

from __future__ import annotations

import numpy as np
from highway_env.road.road import Road
from highway_env.vehicle.objects import Landmark

PAIR_MARGIN = 1e-6  # [m] added to the distance test: float rounding can never drop a pair highway-env keeps


class FastRoad(Road):
    """A ``Road`` whose ``neighbour_vehicles`` reuses lane coordinates during ``act`` and whose ``step``
    runs ``handle_collisions`` only for pairs that pass the distance test."""

    _lane_coordinates: dict | None = None  # (id(lane), id(entity)) -> (longitudinal [m], on the lane)

    def act(self) -> None:
        """highway-env's ``act``, with lane coordinates kept until it returns."""
        self._lane_coordinates = {}
        try:
            super().act()
        finally:
            self._lane_coordinates = None

    def _on_lane(self, lane, entity) -> tuple[float, bool]:
        key = (id(lane), id(entity))
        known = self._lane_coordinates.get(key)
        if known is None:
            longitudinal, lateral = lane.local_coordinates(entity.position)
            known = self._lane_coordinates[key] = (
                longitudinal,
                lane.on_lane(entity.position, longitudinal, lateral, margin=1),
            )
        return known

    def neighbour_vehicles(self, vehicle, lane_index=None):
        """highway-env's leader and follower search on the lane, reading the lane coordinates kept during ``act``."""
        if self._lane_coordinates is None or self.neighbour_vehicles_connected_lanes:
            return super().neighbour_vehicles(vehicle, lane_index)
        lane_index = lane_index or vehicle.lane_index
        if not lane_index:
            return None, None
        lane = self.network.get_lane(lane_index)
        s = self._on_lane(lane, vehicle)[0]
        s_front = s_rear = v_front = v_rear = None
        for other in self.vehicles + self.objects:
            if other is vehicle or isinstance(other, Landmark):
                continue
            s_other, on_lane = self._on_lane(lane, other)
            if not on_lane:
                continue
            if s <= s_other and (s_front is None or s_other <= s_front):
                s_front, v_front = s_other, other
            if s_other < s and (s_rear is None or s_other > s_rear):
                s_rear, v_rear = s_other, other
        return v_front, v_rear

    def step(self, dt: float) -> None:
        """Steps every vehicle by ``dt`` [s], then runs highway-env's collision checks for the pairs that can touch."""
        vehicles = self.vehicles
        for vehicle in vehicles:
            vehicle.step(dt)
        if not vehicles:
            return
        position = np.array([v.position for v in vehicles], dtype=float)
        reach = np.array([v.diagonal / 2 for v in vehicles])
        distance = np.linalg.norm(position[None, :, :] - position[:, None, :], axis=-1)
        # row i: highway-env's threshold for vehicle i checking j
        limit = reach[:, None] + reach[None, :] + np.array([v.speed * dt for v in vehicles])[:, None]
        close = np.triu(distance <= limit + PAIR_MARGIN, k=1)
        for i, vehicle in enumerate(vehicles):  # highway-env's order: i's later vehicles, then the objects
            for j in np.flatnonzero(close[i]):
                vehicle.handle_collisions(vehicles[j], dt)
            for other in self.objects:
                vehicle.handle_collisions(other, dt)


def use_fast_road(road) -> None:
    """Make ``road`` a ``FastRoad`` in place if it is a plain highway-env ``Road`` (other kinds stay as they are)."""
    if type(road) is Road:
        road.__class__ = FastRoad
