"""The function side of the loop: the contract's checks, kinematics, the measurement noise, the tracker, the
actuator and the reference AEB / ACC."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flowdet_plugin.closedloop.actuator import Actuator, ActuatorConfig
from flowdet_plugin.closedloop.contract import (
    Command,
    DetectedObject,
    EgoMotion,
    FunctionError,
    FunctionSpec,
    Vector3,
    as_command,
)
from flowdet_plugin.closedloop.kinematics import min_gap, required_deceleration, time_to_collision
from flowdet_plugin.closedloop.reference import (
    AccConfig,
    AebConfig,
    ReferenceConfig,
    ReferenceFunction,
    idm_acceleration,
)
from flowdet_plugin.closedloop.tracking import Tracker


def test_a_step_answer_outside_the_contract_is_a_one_line_reason():
    assert as_command(None, t=0.0) == Command() and as_command(-3, t=0.0) == Command(-3.0)
    for bad, reason in [
        (float("nan"), "not a finite number"),
        (40.0, "beyond"),
        ("brake", "returned str"),
        (True, "returned bool"),
        (Command(1.0, fcw=1), "booleans"),
    ]:
        with pytest.raises(FunctionError, match=reason) as err:
            as_command(bad, t=1.5)
        assert "\n" not in str(err.value) and "t=1.500 s" in str(err.value)


def test_time_to_collision_and_required_deceleration_count_both_accelerations():
    assert time_to_collision(40.0, (20.0, 0.0), (0.0, 0.0)) == pytest.approx(2.0)
    # a lead braking at 4 m/s^2 from 20 m/s, 30 m ahead, with the ego at 20 m/s: it stops after 5 s and 50 m
    ttc = time_to_collision(30.0, (20.0, 0.0), (20.0, -4.0))
    assert ttc == pytest.approx(math.sqrt(30.0 / 2.0), rel=1e-9)  # 2 t^2 = 30 before the lead stops
    assert time_to_collision(30.0, (20.0, 0.0), (25.0, 0.0)) is None  # it drives away
    # stationary object: stopping 1 m short from 20 m/s over 41 m needs 400 / 80 = 5 m/s^2
    stationary = dict(ego_acceleration=0.0, object_speed=0.0, object_acceleration=0.0, stop_gap=1.0)
    assert required_deceleration(41.0, ego_speed=20.0, reaction_s=0.0, **stationary) == pytest.approx(5.0, rel=1e-6)
    late = required_deceleration(41.0, ego_speed=20.0, reaction_s=0.5, **stationary)  # 10 m gone first
    assert late == pytest.approx(400.0 / 60.0, rel=1e-6)
    # the same speeds, the lead braking: only the lead's own stopping distance helps
    braking = required_deceleration(
        30.0,
        ego_speed=20.0,
        ego_acceleration=0.0,
        object_speed=20.0,
        object_acceleration=-6.0,
        reaction_s=0.0,
        stop_gap=1.0,
    )
    assert braking == pytest.approx(400.0 / (2 * (29.0 + 400.0 / 12.0)), rel=1e-6)
    assert min_gap(30.0, (20.0, -braking), (20.0, -6.0)) == pytest.approx(1.0, abs=1e-6)
    assert (
        required_deceleration(
            50.0,
            ego_speed=10.0,
            ego_acceleration=0.0,
            object_speed=15.0,
            object_acceleration=0.0,
            reaction_s=0.3,
            stop_gap=1.0,
        )
        == 0.0
    )


def test_the_actuator_waits_its_dead_time_then_builds_up_at_its_rate():
    actuator = Actuator(ActuatorConfig(dead_time_s=0.15, build_up_s=0.4, max_deceleration=9.5), tick_s=0.05)
    applied = [actuator.apply(-9.5) for _ in range(14)]
    assert applied[:3] == [0.0, 0.0, 0.0]  # 0.15 s: three ticks of 50 ms
    assert applied[3] == pytest.approx(-9.5 / 0.4 * 0.05)
    assert applied[10] == pytest.approx(-9.5) and min(applied) == -9.5  # full after 0.4 s, never beyond
    assert all(b <= a for a, b in zip(applied, applied[1:]))


def _track_a_braking_target(seed: int, *, frames: int = 60) -> Tracker:
    """A target 60 m ahead at 15 m/s, braking at 3 m/s^2 from t = 1 s, its range measured with 0.5 m noise."""
    rng = np.random.default_rng(seed)
    tracker, dt, ego_speed = Tracker(), 1 / 15, 20.0
    for k in range(frames):
        t = k * dt
        tracker.ego_tick(t, ego_speed)
        tau = max(t - 1.0, 0.0)
        position = 60.0 + 15.0 * t - 1.5 * tau * tau - ego_speed * t
        seen = DetectedObject(
            id=0,
            existence_probability=1.0,
            measurement_time=t,
            position=Vector3(position + rng.normal(0, 0.5), 0.2 + rng.normal(0, 0.1)),
            position_std=Vector3(0.5, 0.1),
        )
        tracker.update(t, [seen])
    return tracker


def test_the_tracker_estimates_speed_and_deceleration_from_noisy_ranges():
    t_end = 59 / 15
    errors = []
    for seed in range(5):
        (track,) = _track_a_braking_target(seed).tracks(t_end, ego_acceleration=0.0)
        assert track.existence_probability > 0.9
        errors.append((track.velocity.x - (15.0 - 3.0 * (t_end - 1.0) - 20.0), track.acceleration.x + 3.0))
    bias = np.abs(np.mean(errors, axis=0))
    assert bias[0] < 0.6 and bias[1] < 0.8  # relative speed [m/s] and acceleration [m/s^2], 5 seeds


def test_the_tracker_drops_a_track_seen_no_more():
    tracker, dt = _track_a_braking_target(0), 1 / 15
    for k in range(60, 80):  # nothing seen for 1.3 s
        tracker.ego_tick(k * dt, 20.0)
        tracker.update(k * dt, [])
    assert tracker.tracks(79 * dt, ego_acceleration=0.0) == []


def _ego(speed: float, set_speed: float | None = None) -> EgoMotion:
    return EgoMotion(
        speed=speed, acceleration=0.0, yaw_rate=0.0, lane=1, set_speed=set_speed or speed, length=5.0, width=2.0
    )


def _track(x: float, closing: float, *, y: float = 0.0, vy: float = 0.0, accel: float = 0.0) -> DetectedObject:
    return DetectedObject(
        id=1,
        existence_probability=0.9,
        measurement_time=0.0,
        position=Vector3(x, y),
        position_std=Vector3(0.5, 0.1),
        velocity=Vector3(-closing, vy),
        velocity_std=Vector3(0.3, 0.1),
        acceleration=Vector3(accel, 0.0),
        acceleration_std=Vector3(0.5, 0.0),
    )


def _aeb(**aeb) -> ReferenceFunction:
    function = ReferenceFunction(ReferenceConfig(acc=None, aeb=AebConfig(**aeb)))
    function.reset(FunctionSpec(name="test", tick_s=1 / 15))
    return function


def test_the_reference_aeb_warns_then_brakes_in_stages_and_holds_to_a_stop():
    aeb = _aeb(confirm_ticks=2, reaction_s=0.0)
    assert aeb.step(0.0, _ego(20.0), [_track(150.0, 20.0)]) == Command()  # 1.4 m/s^2 required: nothing
    for _ in range(2):  # 20^2 / (2 x 53) = 3.8 m/s^2 required: warning and partial braking, once confirmed
        command = aeb.step(0.0, _ego(20.0), [_track(54.0, 20.0)])
    assert command.fcw and command.braking and command.acceleration == pytest.approx(-4.0 * 1.2 / 1.2 * 1.14, abs=0.5)
    assert command.acceleration <= -4.0 and not aeb.full
    for _ in range(2):  # 20^2 / (2 x 29) = 6.9 m/s^2: full braking
        command = aeb.step(0.0, _ego(20.0), [_track(30.0, 20.0)])
    assert command.acceleration == -9.5 and aeb.full
    assert aeb.step(0.0, _ego(10.0), []).acceleration == -9.5  # a lost track: the brake holds
    assert aeb.step(0.0, _ego(0.0), []).acceleration == -9.5  # and at a standstill


def test_the_reference_aeb_does_not_brake_for_an_object_leaving_the_path():
    leaving, staying = _aeb(confirm_ticks=1), _aeb(confirm_ticks=1)
    assert leaving.step(0.0, _ego(20.0), [_track(30.0, 20.0, y=1.0, vy=-3.0)]) == Command()  # 2 m to the right in 1 s
    assert staying.step(0.0, _ego(20.0), [_track(30.0, 20.0, y=1.0)]).braking


def test_the_reference_acc_follows_the_idm():
    acc = AccConfig()
    assert idm_acceleration(acc, speed=25.0, set_speed=25.0, lead=None) == pytest.approx(0.0, abs=1e-9)
    assert idm_acceleration(acc, speed=20.0, set_speed=25.0, lead=None) > 0.0
    assert idm_acceleration(acc, speed=25.0, set_speed=25.0, lead=_track(15.0, 10.0)) == -acc.max_deceleration
    function = ReferenceFunction(ReferenceConfig())
    function.reset(FunctionSpec(name="test", tick_s=1 / 15))
    assert function.step(0.0, _ego(25.0), [_track(15.0, 10.0)]).acceleration == -acc.max_deceleration


def test_a_result_overtaken_by_a_later_frames_is_dropped_not_a_new_track():
    tracker = _track_a_braking_target(0, frames=30)
    t_late = 29 / 15
    seen = tracker.tracks(t_late, ego_acceleration=0.0)
    old = DetectedObject(
        id=0,
        existence_probability=1.0,
        measurement_time=28 / 15,
        position=Vector3(seen[0].position.x + 1.0, 0.2),
        position_std=Vector3(0.5, 0.1),
    )
    tracker.update(28 / 15, [old])  # captured before the last result taken: a slower action's, arriving late
    assert tracker.stale == 1 and [o.id for o in tracker.tracks(t_late, ego_acceleration=0.0)] == [seen[0].id]


def test_the_host_takes_the_results_of_a_tick_in_capture_order():
    from flowdet_plugin.closedloop.host import FunctionHost

    host = FunctionHost(ReferenceFunction(ReferenceConfig()), level="tracks", spec=FunctionSpec(name="t", tick_s=0.1))
    for k in range(3):
        host.step(k * 0.1, _ego(20.0), [])
    at = lambda t, x: (t, [_detection(t, x)])  # noqa: E731
    host.step(0.3, _ego(20.0), [at(0.2, 40.0), at(0.1, 42.0)])  # Hybrid's frame 1 after ODN's frame 2
    assert host.tracker.stale == 0 and len(host.tracker._tracks) == 1


def _detection(t: float, x: float) -> DetectedObject:
    return DetectedObject(
        id=0, existence_probability=1.0, measurement_time=t, position=Vector3(x, 0.0), position_std=Vector3(0.5, 0.1)
    )
