"""A seeded highway-env simulation driven by a scenario spec, one tick per camera frame.

The ego follows its speed profile (piecewise targets ramped at comfortable limits) through
highway-env's own speed controller, with a leader guard so it never drives into a slower vehicle
in its lane. Traffic is highway-env's IDM/MOBIL traffic; it can follow a speed-scale profile
(jams) and is recycled around the ego so the camera keeps seeing traffic on a long run.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import highway_env  # noqa: F401  (registers the env ids)
import numpy as np
from highway_env.envs.common.abstract import AbstractEnv
from highway_env.road.lane import StraightLane

from flowdet_plugin.types import SimSnapshot
from scenarios.fast_road import use_fast_road
from scenarios.highway_state import ego_state, vehicle_state
from scenarios.road_geometry import extract_road_geometry
from scenarios.spec import EgoSpec, LaneChangeSpec, LeadSpec, ScenarioSpec
from scenarios.traffic import ProfiledIDMVehicle, ScriptedLeadVehicle
from scenarios.vehicle_models import VehicleModel, sample_colour, sample_model

_TRAFFIC_CLASS = f"{ProfiledIDMVehicle.__module__}.{ProfiledIDMVehicle.__qualname__}"


def piecewise_value(segments, t: float, loop: bool, *, attr: str) -> float:
    """Value of ``attr`` of the segment active at time ``t`` [s] (profile repeats if ``loop``)."""
    total = sum(s.duration for s in segments)
    if loop:
        t = t % total
    for seg in segments:
        if t < seg.duration:
            return float(getattr(seg, attr))
        t -= seg.duration
    return float(getattr(segments[-1], attr))


class EgoSpeedCommand:
    """Ramps the commanded target speed towards the profile at the spec's acceleration limits."""

    def __init__(self, spec: EgoSpec) -> None:
        self._spec = spec
        self.commanded = spec.initial_speed  # [m/s]

    def profile_target(self, t: float) -> float:
        """Profile target speed [m/s] at time ``t`` [s]."""
        return piecewise_value(self._spec.profile, t, self._spec.loop, attr="speed")

    def update(self, t: float, dt: float) -> float:
        """The commanded speed [m/s] after a step of ``dt`` [s] towards the profile's target at time ``t`` [s],
        within the acceleration limits."""
        step = self.profile_target(t) - self.commanded
        step = float(np.clip(step, -self._spec.max_deceleration * dt, self._spec.max_acceleration * dt))
        self.commanded += step
        return self.commanded


@dataclass(frozen=True)
class EgoControl:
    """A controller's input to the ego for one tick: a ``target_speed`` [m/s] for highway-env's own speed loop
    (a first-order lag), or an ``acceleration`` [m/s^2] applied as it is (a brake / drive actuator's output)."""

    target_speed: float | None = None
    acceleration: float | None = None

    def __post_init__(self) -> None:
        if (self.target_speed is None) == (self.acceleration is None):
            raise ValueError("ego control: give a target_speed or an acceleration, one of them")
        value = self.target_speed if self.acceleration is None else self.acceleration
        if not np.isfinite(value) or (self.target_speed is not None and value < 0):
            raise ValueError(f"ego control: expected a finite value (a target speed >= 0 m/s), got {value}")


@dataclass(kw_only=True)
class ScriptedVehicle:
    """A scripted vehicle on the road: its spec, the highway-env vehicle, its speed command and when
    its lane change began [s] (None: not yet)."""

    spec: LeadSpec
    vehicle: ScriptedLeadVehicle
    command: EgoSpeedCommand
    lane_change_t: float | None = None
    name: str = ""


@dataclass
class _Identity:
    track_id: int
    model: VehicleModel
    colour: tuple[float, float, float]
    nominal_speed: float  # [m/s]


def _env_config(spec: ScenarioSpec) -> dict:
    fps = spec.camera.fps
    config = {
        "simulation_frequency": fps,
        "policy_frequency": fps,
        "duration": 10 * spec.duration + 1000,
        "other_vehicles_type": _TRAFFIC_CLASS,
        "offroad_terminal": False,
        "observation": {"type": "Kinematics"},
        "action": {"type": "DiscreteMetaAction"},
    }
    if spec.env_id.startswith("roundabout") and spec.env_id != "roundabout-v0":
        config["vehicles_count"] = spec.road.vehicles_count
    if spec.env_id == "highway-v0":
        config.update(
            lanes_count=spec.road.lanes_count,
            vehicles_count=spec.road.vehicles_count,
            vehicles_density=spec.road.vehicles_density,
            initial_lane_id=spec.ego.lane_id,
        )
    return config


class ScenarioSimulation:
    """highway-env run for one scenario and seed. ``step()`` advances one tick of 1/fps seconds."""

    LEADER_HEADWAY = 1.5  # [s] time gap the ego's leader guard keeps
    LEADER_STANDSTILL_GAP = 6.0  # [m] bumper gap kept at standstill

    def __init__(self, spec: ScenarioSpec, seed: int | None = None) -> None:
        self.spec = spec
        self.seed = spec.seed if seed is None else int(seed)
        self.dt = 1.0 / spec.camera.fps  # [s]
        self.tick = 0
        self._rng = np.random.default_rng([self.seed, 20261213])
        self._next_id = 0
        self._identities: dict[object, _Identity] = {}
        self.env = gym.make(spec.env_id, config=_env_config(spec), render_mode=None)
        self.env.reset(seed=self.seed)
        self.core = self.env.unwrapped
        self._idle_action = self.core.action_type.actions_indexes["IDLE"]
        # highway-env's step() also builds an observation, a reward and an info dict that nothing here
        # reads (a third of a tick at 40 vehicles); where the env keeps AbstractEnv's step, only its
        # dynamics are run: the same world, bit for bit (tests/scenarios/test_fast_road.py).
        self.dynamics_only = type(self.core).step is AbstractEnv.step
        use_fast_road(self.core.road)
        self.ego = self.core.vehicle
        self.ego.speed = spec.ego.initial_speed
        self.ego.target_speed = spec.ego.initial_speed
        self.ego_command = EgoSpeedCommand(spec.ego)
        self.limited_by_leader = False
        self._init_traffic()
        self.scripted = [self._add_scripted(name, v) for name, v in spec.scripted_vehicles()]
        self.road_geometry = extract_road_geometry(self.core.road.network, self._region_of_interest())

    # --- setup --------------------------------------------------------------------------
    def _region_of_interest(self) -> tuple[float, float, float, float]:
        """World (x, y) region the ego can reach in this clip, padded by the render range [m]."""
        reach = 40.0 * self.spec.duration + self.spec.camera.far + 50.0
        x, y = self.ego.position
        return (x - reach, y - reach, x + reach, y + reach)

    def _traffic_vehicles(self) -> list:
        return [v for v in self.core.road.vehicles if v is not self.ego]

    def _speed_scale(self, t: float) -> float:
        profile = self.spec.traffic.speed_profile
        return piecewise_value(profile, t, True, attr="scale") if profile else 1.0

    def _adopt(self, vehicle, speed: float | None = None) -> None:
        """Give a traffic vehicle a stable id, a model (its LENGTH/WIDTH) and a nominal speed."""
        model = sample_model(self._rng, self.spec.traffic.class_mix)
        lo, hi = self.spec.traffic.speed_range
        nominal = float(self._rng.uniform(lo, hi))
        self._identify(vehicle, model, nominal)
        target = nominal * self._speed_scale(self.tick * self.dt)
        vehicle.target_speed = target
        vehicle.speed = target if speed is None else speed

    def _identify(self, vehicle, model: VehicleModel, nominal_speed: float) -> None:
        """A stable id, a colour and ``model``'s size for ``vehicle``."""
        self._identities[vehicle] = _Identity(self._next_id, model, sample_colour(self._rng), nominal_speed)
        self._next_id += 1
        vehicle.LENGTH, vehicle.WIDTH = model.length, model.width
        vehicle.diagonal = float(np.hypot(model.length, model.width))

    def _add_scripted(self, name: str, spec: LeadSpec) -> ScriptedVehicle:
        """A scripted vehicle ``spec.gap`` [m] ahead of the ego's front bumper, in the lane ``spec.lane``
        relative to the ego's, ``spec.lateral_offset`` [m] to the left of that lane's centre."""
        lane_index = self._lane_beside(spec.lane)
        lane = self.core.road.network.get_lane(lane_index)
        model = sample_model(self._rng, {spec.category: 1.0})
        s = lane.local_coordinates(self.ego.position)[0] + self.ego.LENGTH / 2 + spec.gap + model.length / 2
        lateral = -spec.lateral_offset  # highway-env's lateral axis points to the driver's right
        vehicle = ScriptedLeadVehicle(
            self.core.road,
            lane.position(s, lateral),
            lane.heading_at(s),
            spec.initial_speed,
            max_acceleration=spec.max_acceleration,
            max_deceleration=spec.max_deceleration,
        )
        self._identify(vehicle, model, spec.initial_speed)
        vehicle.lane_index, vehicle.lane, vehicle.target_lane_index = lane_index, lane, lane_index
        vehicle.hold_heading = spec.lateral_offset != 0.0
        self.core.road.vehicles.append(vehicle)
        command = EgoSpeedCommand(
            EgoSpec(
                profile=spec.profile,
                initial_speed=spec.initial_speed,
                max_acceleration=spec.max_acceleration,
                max_deceleration=spec.max_deceleration,
                loop=spec.loop,
            )
        )
        return ScriptedVehicle(spec=spec, vehicle=vehicle, command=command, name=name)

    def _lane_beside(self, offset: int) -> tuple:
        """The lane index ``offset`` lanes from the ego's (highway-env's lane order) on its road."""
        start, end, lane_id = self.ego.lane_index
        return (start, end, lane_id + offset)

    def _start_lane_changes(self, t: float) -> None:
        """Steer each scripted vehicle whose lane-change trigger is met into its new lane (once)."""
        for scripted in self.scripted:
            change = scripted.spec.lane_change
            if change is None or scripted.lane_change_t is not None or scripted.vehicle.crashed:
                continue
            if self._triggered(change, scripted.vehicle, t):
                scripted.lane_change_t = t
                scripted.vehicle.hold_heading = False
                scripted.vehicle.target_lane_index = self._lane_beside(change.to_lane)

    def _triggered(self, change: LaneChangeSpec, vehicle, t: float) -> bool:
        """Whether a trigger of ``change`` that is set is met at ``t`` [s]."""
        if change.at_s is not None and t >= change.at_s - 1e-9:
            return True
        ego_ttc = self._longitudinal_ttc(vehicle) if change.ego_ttc_s is not None else None
        if ego_ttc is not None and ego_ttc <= change.ego_ttc_s:
            return True
        if change.ahead_ttc_s is not None:
            front, _ = self.core.road.neighbour_vehicles(vehicle, vehicle.lane_index)
            if front is not None:
                gap = vehicle.lane_distance_to(front) - (vehicle.LENGTH + front.LENGTH) / 2
                closing = float(vehicle.speed - front.speed)
                return closing > 0.1 and max(gap, 0.0) / closing <= change.ahead_ttc_s
        return False

    def _longitudinal_gap(self, vehicle) -> float:
        """Bumper gap [m] from the ego's front to ``vehicle``'s rear along the ego's lane (negative: behind)."""
        ds = (
            self.ego.lane.local_coordinates(vehicle.position)[0] - self.ego.lane.local_coordinates(self.ego.position)[0]
        )
        return float(ds - (self.ego.LENGTH + vehicle.LENGTH) / 2)

    def _longitudinal_ttc(self, vehicle) -> float | None:
        """The ego's time-to-collision [s] with ``vehicle`` along the road, or None when not closing in on it."""
        gap, closing = self._longitudinal_gap(vehicle), float(self.ego.speed - vehicle.speed)
        return max(gap, 0.0) / closing if closing > 0.1 and gap > -vehicle.LENGTH else None

    def _init_traffic(self) -> None:
        if self.spec.traffic.recycle:
            self._populate_window()
            return
        for vehicle in self._traffic_vehicles():
            self._adopt(vehicle)
        self._remove_overlaps()

    def _populate_window(self) -> None:
        """Replace the env's traffic by ``vehicles_count`` vehicles spread over the recycling window."""
        for vehicle in self._traffic_vehicles():
            self.core.road.vehicles.remove(vehicle)
        traffic = self.spec.traffic
        ego_s = self.ego.lane.local_coordinates(self.ego.position)[0]
        for _ in range(self.spec.road.vehicles_count):
            self._spawn(
                lambda: ego_s + float(self._rng.uniform(-traffic.window_behind, traffic.window_ahead)),
                tries=30,
                gap=8.0,
            )

    def _longitudinal_gap_ok(self, a, b, margin: float) -> bool:
        if a.lane_index != b.lane_index:
            return True
        sa = a.lane.local_coordinates(a.position)[0]
        sb = a.lane.local_coordinates(b.position)[0]
        return abs(sa - sb) >= (a.LENGTH + b.LENGTH) / 2 + margin

    def _remove_overlaps(self) -> None:
        """Drop vehicles whose new (larger) model overlaps a kept vehicle in the same lane."""
        kept = [self.ego]
        for vehicle in self._traffic_vehicles():
            if all(self._longitudinal_gap_ok(vehicle, other, 3.0) for other in kept):
                kept.append(vehicle)
            else:
                self.core.road.vehicles.remove(vehicle)

    def _blocks_ego_lane(self, vehicle) -> bool:
        clear = self.spec.traffic.ego_lane_clear_ahead
        if clear <= 0 or vehicle.lane_index != self.ego.lane_index:
            return False
        ds = (
            self.ego.lane.local_coordinates(vehicle.position)[0] - self.ego.lane.local_coordinates(self.ego.position)[0]
        )
        return 0.0 < ds < clear

    # --- per tick -----------------------------------------------------------------------
    def step(self, control: EgoControl | None = None) -> None:
        """Advance the simulation by one tick (1/fps seconds).

        By default the ego follows the scenario's speed profile, guarded by the ground-truth gap to
        its leader. A ``control`` (a closed-loop controller's) replaces both: nothing then keeps the ego
        from hitting what it did not see.
        """
        t = self.tick * self.dt
        scale = self._speed_scale(t)
        self._start_lane_changes(t)
        for scripted in self.scripted:
            scripted.vehicle.scripted_speed = scripted.command.update(t, self.dt)
        mine = {id(s.vehicle) for s in self.scripted}
        for vehicle in self._traffic_vehicles():
            if id(vehicle) in mine:
                continue
            identity = self._identities.get(vehicle)
            if identity is None:  # spawned by the env itself (e.g. merge / roundabout)
                self._adopt(vehicle, speed=vehicle.speed)
                identity = self._identities[vehicle]
            vehicle.target_speed = identity.nominal_speed * scale
        commanded = self.ego_command.update(t, self.dt)
        self.limited_by_leader = False
        if control is None:
            guard = self._leader_safe_speed()
            self.limited_by_leader = guard < commanded
            self.ego.target_speed = min(commanded, guard)
        elif control.acceleration is not None:
            # highway-env's speed loop gives KP_A (target - v): this target makes it exactly the acceleration,
            # no faster than what stops the ego within the tick (it never reverses)
            a = max(control.acceleration, -self.ego.speed / self.dt)
            self.ego.target_speed = float(self.ego.speed + a / self.ego.KP_A)
        else:
            self.ego.target_speed = control.target_speed
        self._advance_env()
        if control is not None and control.acceleration is not None:
            self.ego.speed = max(float(self.ego.speed), 0.0)  # a rounding step below 0 at the stop
        self.tick += 1
        if self.spec.traffic.recycle:
            self._recycle()
        self._forget_removed()

    def _advance_env(self) -> None:
        """One env tick: AbstractEnv.step's clock and dynamics, or the env's own step where it has one."""
        if self.dynamics_only:
            self.core.time += 1 / self.core.config["policy_frequency"]
            self.core._simulate(self._idle_action)
        else:
            self.core.step(self._idle_action)

    def leader(self) -> tuple[float, float] | None:
        """Ground truth: bumper gap [m] and speed [m/s] of the vehicle ahead in the ego's lane, or None."""
        front, _ = self.core.road.neighbour_vehicles(self.ego, self.ego.lane_index)
        if front is None:
            return None
        return self.ego.lane_distance_to(front) - (self.ego.LENGTH + front.LENGTH) / 2, float(front.speed)

    def scripted_states(self) -> list[dict]:
        """Ground truth of each scripted vehicle still on the road, in spec order: ``name`` (lead,
        scripted[i]), longitudinal bumper ``gap_m`` [m] and ``speed`` [m/s], ``lane`` relative to the
        ego's, ``lane_change_s`` (when its lane change began, or None) and ``crashed``."""
        ego_lane = self.ego.lane_index[2]
        return [
            {
                "name": s.name,
                "gap_m": round(self._longitudinal_gap(s.vehicle), 4),
                "speed": round(float(s.vehicle.speed), 4),
                "lane": int(s.vehicle.lane_index[2] - ego_lane),
                "lane_change_s": s.lane_change_t,
                "crashed": bool(s.vehicle.crashed),
            }
            for s in self.scripted
        ]

    def _leader_safe_speed(self) -> float:
        """Highest target speed [m/s] that keeps the time gap to the ego's leader (inf if none)."""
        leader = self.leader()
        if leader is None:
            return float("inf")
        gap, speed = leader
        return max(0.0, speed + (gap - self.LEADER_STANDSTILL_GAP) / self.LEADER_HEADWAY)

    def _recycle(self) -> None:
        """Vehicles leaving the window around the ego respawn at its opposite edge (new ids)."""
        if not isinstance(self.ego.lane, StraightLane):
            return
        traffic = self.spec.traffic
        ego_s = self.ego.lane.local_coordinates(self.ego.position)[0]
        for vehicle in self._traffic_vehicles():
            ds = self.ego.lane.local_coordinates(vehicle.position)[0] - ego_s
            if -traffic.window_behind <= ds <= traffic.window_ahead:
                continue
            self.core.road.vehicles.remove(vehicle)
            if ds < 0:  # it fell behind (traffic slower than the ego): enter far ahead
                self._spawn(lambda: ego_s + traffic.window_ahead - float(self._rng.uniform(0.0, 30.0)))
            else:
                self._spawn(lambda: ego_s - traffic.window_behind + float(self._rng.uniform(0.0, 30.0)))

    def _spawn(self, draw_station, tries: int = 8, gap: float = 10.0) -> None:
        """Add one vehicle at a station from ``draw_station()`` [m] in a random lane of the ego's
        road, if some try keeps ``gap`` [m] to other vehicles (and the ego's lane clear ahead)."""
        edge = self.ego.lane_index[:2]
        lanes = self.core.road.network.graph[edge[0]][edge[1]]
        for _ in range(tries):
            lane_id = int(self._rng.integers(len(lanes)))
            s = draw_station()
            lane = lanes[lane_id]
            candidate = ProfiledIDMVehicle(self.core.road, lane.position(s, 0.0), lane.heading_at(s), 0.0)
            self._adopt(candidate)
            others = self._traffic_vehicles() + [self.ego]
            if not self._blocks_ego_lane(candidate) and all(
                self._longitudinal_gap_ok(candidate, o, gap) for o in others
            ):
                candidate.randomize_behavior()
                self.core.road.vehicles.append(candidate)
                return
            del self._identities[candidate]
            self._next_id -= 1

    def _forget_removed(self) -> None:
        alive = set(map(id, self.core.road.vehicles))
        for vehicle in [v for v in self._identities if id(v) not in alive]:
            del self._identities[vehicle]
        self.scripted = [s for s in self.scripted if id(s.vehicle) in alive]  # recycled out of the window

    # --- read-only state ----------------------------------------------------------------
    @property
    def t(self) -> float:
        """Simulation time [s] = tick / fps (docs/design.md §3)."""
        return self.tick * self.dt

    def snapshot(self) -> SimSnapshot:
        """World-frame state of the ego and all identified traffic (pybullet axes, docs/design.md §3)."""
        vehicles = []
        for vehicle in self._traffic_vehicles():
            ident = self._identities[vehicle]
            vehicles.append(
                vehicle_state(
                    vehicle,
                    ident.track_id,
                    ident.model,
                    colour=ident.colour,
                    length=ident.model.length,
                    width=ident.model.width,
                )
            )
        return SimSnapshot(tick=self.tick, t=self.t, ego=ego_state(self.ego), vehicles=tuple(vehicles))

    def close(self) -> None:
        """Closes the highway-env environment."""
        self.env.close()
