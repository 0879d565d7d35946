import numpy as np
import pytest
import yaml

from flowdet_plugin.sources.regimes import label_regimes
from flowdet_plugin.types import Regime
from scenarios.catalogue import ScenarioError, catalogue_names, load_scenario, parse_scenario
from scenarios.simulation import ScenarioSimulation


def _drive(spec, seed=None, ticks=None):
    sim = ScenarioSimulation(spec, seed)
    snaps, limited, targets = [], [], []
    for _ in range(ticks or spec.frame_count):
        targets.append(sim.ego_command.profile_target(sim.t))
        snaps.append(sim.snapshot())
        limited.append(sim.limited_by_leader)
        sim.step()
    sim.close()
    return snaps, np.array(limited), np.array(targets)


def test_catalogue_has_required_scenarios_and_envs():
    names = catalogue_names()
    assert {"stop_and_go", "cruise", "jam", "dense_traffic"} <= set(names)
    assert any(load_scenario(n).env_id != "highway-v0" for n in names)


def test_unknown_scenario_is_named():
    with pytest.raises(ScenarioError, match="unknown scenario 'nope'.*stop_and_go"):
        load_scenario("nope")


def test_missing_yaml_file_is_named(tmp_path):
    with pytest.raises(ScenarioError, match="not found.*missing.yaml"):
        load_scenario(tmp_path / "missing.yaml")


@pytest.mark.parametrize(
    "patch, where",
    [
        ({"camra": {"fps": 10}}, "camra: unknown field"),
        ({"camera": {"fsp": 10}}, "camera.fsp: unknown field"),
        ({"camera": {"fps": -5}}, "camera.fps"),
        ({"camera": {"width": 0}}, "camera.width"),
        ({"camera": {"height": 0}}, "camera.height"),
    ],
)
def test_bad_fields_are_named(patch, where):
    data = load_scenario("cruise").model_dump(mode="json")
    for key, value in patch.items():
        data[key] = {**data.get(key, {}), **value} if isinstance(data.get(key), dict) else value
    with pytest.raises(ScenarioError) as err:
        parse_scenario(yaml.safe_dump(data), "my.yaml")
    assert "my.yaml" in str(err.value) and where in str(err.value)


def test_recycling_off_highway_is_rejected():
    data = load_scenario("roundabout").model_dump(mode="json")
    data["traffic"]["recycle"] = True
    with pytest.raises(ScenarioError, match="traffic.recycle is only supported on highway-v0"):
        parse_scenario(yaml.safe_dump(data), "r.yaml")


@pytest.mark.slow
def test_stop_and_go_really_stops_and_moves():
    spec = load_scenario("stop_and_go")
    snaps, _, _ = _drive(spec)
    speeds = np.array([s.ego.speed for s in snaps])
    assert speeds.min() < 0.1 and speeds.max() > 15.0
    regimes = set(label_regimes(speeds, spec.camera.fps))
    assert {Regime.STOPPED, Regime.MOVING, Regime.TRANSITION} <= regimes


@pytest.mark.slow
def test_ego_tracks_profile_once_settled():
    spec = load_scenario("stop_and_go")
    snaps, limited, targets = _drive(spec)
    speeds = np.array([s.ego.speed for s in snaps])
    fps = spec.camera.fps
    # settled: the target has not changed for (ramp time + 2 s) and no leader limited the ego
    # in the last 2 s
    settled_from = np.zeros(len(targets))
    for c in np.flatnonzero(np.diff(targets)) + 1:
        delta = targets[c] - targets[c - 1]
        rate = spec.ego.max_acceleration if delta > 0 else spec.ego.max_deceleration
        settled_from[c:] = c / fps + abs(delta) / rate + 2.0  # ramp + controller lag
    since_ok = np.arange(len(targets)) / fps >= settled_from
    recently_limited = np.convolve(limited.astype(float), np.ones(int(2 * fps)), mode="full")[: len(limited)] > 0
    settled = since_ok & ~recently_limited
    assert settled.sum() > 3 * fps
    assert np.abs(speeds[settled] - targets[settled]).max() <= 1.0


@pytest.mark.slow
def test_dense_traffic_has_60_vehicles_near_ego():
    spec = load_scenario("dense_traffic")
    snaps, _, _ = _drive(spec, ticks=150)
    near = [sum(np.hypot(v.x - s.ego.x, v.y - s.ego.y) < 150 for v in s.vehicles) for s in snaps]
    assert spec.road.lanes_count >= 4 and np.median(near) >= 60


def test_jam_stops_traffic_and_ego_together():
    spec = load_scenario("jam")
    snaps, _, _ = _drive(spec, ticks=int(13 * spec.camera.fps))
    last = snaps[-1]
    assert last.ego.speed < 0.1
    near = [v.speed for v in last.vehicles if abs(v.x - last.ego.x) < 80]
    assert near and 0.0 <= min(near) and max(near) < 0.05  # really stopped: no creeping, no reversing


def test_same_seed_same_traffic_other_seed_differs():
    spec = load_scenario("cruise")
    a, _, _ = _drive(spec, seed=7, ticks=30)
    b, _, _ = _drive(spec, seed=7, ticks=30)
    c, _, _ = _drive(spec, seed=8, ticks=30)
    assert a == b
    assert a != c


def test_regimes_mark_a_second_around_each_change_as_transition():
    fps = 10.0
    speeds = [0.0] * 30 + [10.0] * 30  # a step from stopped to moving at frame 30
    labels = label_regimes(speeds, fps)
    assert labels[:20] == [Regime.STOPPED] * 20
    assert labels[20:40] == [Regime.TRANSITION] * 20  # within 1 s (10 frames) of the change
    assert labels[40:] == [Regime.MOVING] * 20
    assert label_regimes([1.0], fps) == [Regime.TRANSITION]  # between 0.5 and 2 m/s
