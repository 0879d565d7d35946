"""The exact shortcuts of highway-env's neighbour search and collision checks (scenarios/fast_road.py): the world
stays as highway-env leaves it, tick for tick."""

from __future__ import annotations

import numpy as np
import pytest
from highway_env.road.road import Road

from scenarios.catalogue import load_scenario
from scenarios.fast_road import FastRoad
from scenarios.simulation import EgoControl, ScenarioSimulation


def _road_with(placed: list[tuple[int, float, float]]):
    """A 2-lane straight highway-env road with IDM vehicles at (lane, station [m], lateral offset [m])."""
    from highway_env.road.road import RoadNetwork
    from highway_env.vehicle.behavior import IDMVehicle

    network = RoadNetwork.straight_road_network(lanes=2, length=1000)
    road = FastRoad(network=network, np_random=np.random.default_rng(0))
    for lane_id, station, lateral in placed:
        lane = network.get_lane(("0", "1", lane_id))
        road.vehicles.append(IDMVehicle(road, lane.position(station, lateral), 0.0, 20.0))
    return road


@pytest.mark.slow
@pytest.mark.parametrize("name, ticks, ram", [("dense_traffic", 40, False), ("lead_brake", 150, True)])
def test_the_fast_road_and_dynamics_only_ticks_leave_the_world_as_highway_env_does(name, ticks, ram):
    """``ram``: the ego holds 30 m/s into the braking lead, so crashes and impacts are compared too."""
    spec = load_scenario(name)
    fast, plain = ScenarioSimulation(spec, 3), ScenarioSimulation(spec, 3)
    assert fast.dynamics_only and isinstance(fast.core.road, FastRoad)
    plain.dynamics_only = False  # highway-env's own step: observation, reward and info too
    plain.core.road.__class__ = Road  # highway-env's neighbour search and collision checks
    for _ in range(ticks):
        for sim in (fast, plain):
            sim.step(EgoControl(target_speed=30.0) if ram else None)
        assert fast.snapshot() == plain.snapshot()
        assert [v.crashed for v in fast.core.road.vehicles] == [v.crashed for v in plain.core.road.vehicles]
        assert all(
            np.array_equal(a.impact if a.impact is not None else [], b.impact if b.impact is not None else [])
            for a, b in zip(fast.core.road.vehicles, plain.core.road.vehicles)
        )
    assert fast.core.time == plain.core.time and fast.core.steps == plain.core.steps
    assert fast.ego.crashed is ram
    fast.close()
    plain.close()


def test_the_fast_neighbour_search_breaks_ties_as_highway_env_does():
    """Equal stations ahead (the last listed wins), behind (the first wins), beside the asker (ahead), both
    lanes asked about, and an entity off every lane (no neighbours)."""
    road = _road_with([(0, 100.0, 0.0), (0, 100.0, 1.0), (0, 130.0, 0.5), (0, 130.0, -0.5), (0, 70.0, 0.3),
                       (0, 70.0, -0.3), (1, 100.0, 0.0), (1, 160.0, 0.0)])  # fmt: skip
    stray = road.vehicles[-1]
    stray.lane_index = None  # a vehicle highway-env could not place on a lane: no neighbours either way
    road._lane_coordinates = {}  # as inside act()
    for vehicle in road.vehicles:
        for lane_index in (None, ("0", "1", 0), ("0", "1", 1)):
            fast = road.neighbour_vehicles(vehicle, lane_index)
            assert fast == Road.neighbour_vehicles(road, vehicle, lane_index), (
                road.vehicles.index(vehicle),
                lane_index,
            )
    front, rear = road.neighbour_vehicles(road.vehicles[0])
    assert front is road.vehicles[1] and rear is road.vehicles[4]  # the tie beside it counts ahead; first of the rear
    assert road.neighbour_vehicles(stray) == (None, None)


def test_the_fast_collision_checks_crash_and_push_the_pairs_highway_env_does():
    """Overlapping neighbours in the list, an overlap far apart in it, a near miss and a lone vehicle."""
    import copy

    placed = [(0, 100.0, 0.0), (0, 103.0, 0.2), (1, 300.0, 0.0), (0, 500.0, 0.0), (1, 301.5, 0.0), (0, 108.6, 0.0)]
    fast = _road_with(placed)
    plain = copy.deepcopy(fast)
    plain.__class__ = Road
    for road in (fast, plain):
        road.step(1 / 15)
    crashed = [v.crashed for v in fast.vehicles]
    assert crashed == [v.crashed for v in plain.vehicles] == [True, True, True, False, True, False]
    for a, b in zip(fast.vehicles, plain.vehicles):
        assert np.array_equal(a.impact if a.impact is not None else [], b.impact if b.impact is not None else [])
        assert np.array_equal(a.position, b.position)


def _impact_as_highway_env_sets_it(road: FastRoad, dt: float) -> None:
    """Step ``road`` and a plain highway-env copy of it: the first vehicle gets the same coming impact in both."""
    import copy

    plain = copy.deepcopy(road)
    plain.__class__ = Road
    for r in (road, plain):
        r.step(dt)
    assert plain.vehicles[0].impact is not None and np.abs(plain.vehicles[0].impact).sum() > 0
    assert np.array_equal(road.vehicles[0].impact, plain.vehicles[0].impact)


def test_a_pair_at_the_edge_of_the_distance_test_is_still_checked():
    """A stopped car and one driving at it, 0.5 um inside highway-env's distance test after the step: kept, so
    the coming impact is set as highway-env sets it."""
    from highway_env.vehicle.behavior import IDMVehicle

    road = _road_with([(0, 500.0, 0.0)])
    stopped = road.vehicles[0]
    stopped.speed = 0.0
    dt = 1 / 15
    edge = stopped.diagonal  # both 5 m x 2 m: half a diagonal each, no travel for the stopped one
    lane = road.network.get_lane(("0", "1", 0))
    road.vehicles.append(IDMVehicle(road, lane.position(500.0 + edge - 5e-7 + 30.0 * dt, 0.0), np.pi, 30.0))
    _impact_as_highway_env_sets_it(road, dt)


def test_the_distance_test_counts_the_checking_vehicles_own_travel():
    """A car driving at a stopped one, listed first: the pair is beyond the two half diagonals but within them
    plus its travel in the step, so highway-env checks it (and sets the coming impact); so must the fast road."""

    from highway_env.vehicle.behavior import IDMVehicle

    dt = 1 / 15
    road = _road_with([])
    lane = road.network.get_lane(("0", "1", 0))
    road.vehicles.append(IDMVehicle(road, lane.position(500.0, 0.0), 0.0, 30.0))
    mover = road.vehicles[0]
    gap = mover.diagonal + 0.5 * 30.0 * dt  # after the step: half a step's travel beyond the half diagonals
    road.vehicles.append(IDMVehicle(road, lane.position(500.0 + 30.0 * dt + gap, 0.0), 0.0, 0.0))
    _impact_as_highway_env_sets_it(road, dt)


def test_only_a_plain_road_is_made_fast():
    from highway_env.road.regulation import RegulatedRoad
    from highway_env.road.road import RoadNetwork

    from scenarios.fast_road import use_fast_road

    plain, regulated = Road(network=RoadNetwork.straight_road_network()), RegulatedRoad(network=RoadNetwork())
    use_fast_road(plain)
    use_fast_road(regulated)
    assert type(plain) is FastRoad and type(regulated) is RegulatedRoad
