"""The reference tracker: one Kalman filter per object (filterpy), gating, assignment and existence.

State per track: the object's rear face along the road X [m] (in the ego's odometer frame: the distance the
ego's front bumper has travelled, plus the measured ``position.x``), its speed V [m/s] and acceleration A
[m/s^2] along the road (constant acceleration, white jerk of ``jerk_psd``), and its lateral offset Y [m]
and rate [m/s] in the ego frame (constant velocity, ``lateral_psd``). The ego's own motion is known (its
speed each tick, integrated as the simulator does), so X, V and A are the object's own, not relative:
a braking ego does not look like an accelerating target.

Each result (the detections of one frame, at its capture time) is associated with the tracks predicted
to that time (the results of one tick are taken in capture order; one older than a result already taken,
overtaken by a faster action's, is dropped and counted in ``stale``): Mahalanobis distance in the
measurement space, gated at the chi-square 99 % point for two degrees of freedom, assigned by the Hungarian
method (scipy). A matched track is updated with the
detection's own position standard deviation (``measurements.py``: it grows with the range squared);
an unmatched detection starts a track (speed prior: anywhere from standstill to the ego's speed); an
unmatched track loses existence. Existence probability p: a hit sets p <- p + ``hit_gain`` (1 - p), a
miss p <- ``miss_factor`` p. A track is reported once p reaches ``confirm``, until it falls below
``release``; it is dropped below ``drop`` or ``timeout_s`` after its last hit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import KalmanFilter
from pydantic import BaseModel, ConfigDict, Field, model_validator
from scipy.optimize import linear_sum_assignment

from flowdet_plugin.closedloop.contract import DetectedObject, Vector3

GATE_CHI2 = 9.21  # chi-square 99 % point, 2 degrees of freedom
NOT_ASSIGNED = 1e9  # the cost of a pair outside the gate
H = np.array([[1.0, 0, 0, 0, 0], [0, 0, 0, 1.0, 0]])  # the measurement: X and Y


class TrackerConfig(BaseModel):
    """The reference tracker's noise model and track management."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)
    jerk_psd: float = Field(20.0, gt=0.0, description="longitudinal white-jerk spectral density [m^2/s^5]")
    lateral_psd: float = Field(0.3, gt=0.0, description="lateral white-acceleration spectral density [m^2/s^3]")
    acceleration_std: float = Field(3.0, gt=0.0, description="a new track's acceleration prior [m/s^2]")
    hit_gain: float = Field(0.4, gt=0.0, le=1.0, description="a hit: p <- p + hit_gain (1 - p)")
    miss_factor: float = Field(0.8, gt=0.0, lt=1.0, description="a miss: p <- miss_factor p")
    initial_existence: float = Field(0.4, gt=0.0, lt=1.0)
    confirm: float = Field(0.6, gt=0.0, le=1.0, description="reported from this existence probability")
    release: float = Field(0.3, gt=0.0, le=1.0, description="no longer reported below this")
    drop: float = Field(0.1, gt=0.0, le=1.0, description="dropped below this")
    timeout_s: float = Field(1.0, gt=0.0, description="dropped this long after its last hit [s]")

    @model_validator(mode="after")
    def _ordered(self) -> TrackerConfig:
        if not self.drop <= self.release <= self.confirm:
            raise ValueError(f"tracker: drop <= release <= confirm, got {self.drop}, {self.release}, {self.confirm}")
        return self


def _transition(dt: float, config: TrackerConfig) -> tuple[np.ndarray, np.ndarray]:
    """F and Q of the five-state model over ``dt`` [s]."""
    F = np.eye(5)
    F[0, 1], F[0, 2], F[1, 2], F[3, 4] = dt, dt * dt / 2.0, dt, dt
    Q = np.zeros((5, 5))
    Q[:3, :3] = Q_continuous_white_noise(dim=3, dt=dt, spectral_density=config.jerk_psd)
    Q[3:, 3:] = Q_continuous_white_noise(dim=2, dt=dt, spectral_density=config.lateral_psd)
    return F, Q


@dataclass
class Track:
    id: int
    kf: KalmanFilter
    t: float  # [s] the time its state is at
    last_hit: float  # [s]
    existence: float
    reported: bool = False


class Tracker:
    """``ego_tick(t, speed)`` each tick, ``update(t_capture, detections)`` per arrived result, ``tracks(t, ...)``."""

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config or TrackerConfig()
        self._tracks: list[Track] = []
        self._next_id = 0
        self._ticks: dict[float, tuple[float, float]] = {}  # tick time [s] (rounded) -> (travel [m], speed [m/s])
        self._last: tuple[float, float, float] | None = None  # (t, travel, speed) at the last tick
        self._latest: float | None = None  # [s] the latest capture time taken
        self.stale = 0  # results dropped: older than one already taken

    # --- the ego's own motion -----------------------------------------------------------------
    def ego_tick(self, t: float, speed: float) -> None:
        """The ego's speed [m/s] at tick ``t`` [s]: its travel integrates the speed of each tick over the next."""
        travel = 0.0 if self._last is None else self._last[1] + self._last[2] * (t - self._last[0])
        self._last = (t, travel, speed)
        self._ticks[round(t, 6)] = (travel, speed)

    def _tick(self, t: float) -> tuple[float, float]:
        """The bumper's travel [m] and the ego's speed [m/s] at tick ``t`` [s]."""
        found = self._ticks.get(round(t, 6))
        if found is None:
            raise ValueError(f"tracker: no ego tick at t={t} s (a measurement's capture time must be a tick's)")
        return found

    # --- measurements -------------------------------------------------------------------------
    def update(self, t_capture: float, detections: list[DetectedObject]) -> None:
        """The detections of the frame captured at ``t_capture`` [s] (a tick's: the ego's speed then is a new
        track's speed prior)."""
        if self._latest is not None and t_capture < self._latest - 1e-9:
            self.stale += 1  # overtaken by a later frame's result: its information is older than the tracks'
            return
        self._latest = t_capture
        travel, ego_speed = self._tick(t_capture)
        live = self._tracks
        for track in live:
            self._predict(track, t_capture)
        z = [np.array([travel + d.position.x, d.position.y]) for d in detections]
        R = [np.diag([d.position_std.x**2, d.position_std.y**2]) for d in detections]
        matched: dict[int, int] = {}
        if live and detections:
            cost = np.full((len(live), len(detections)), NOT_ASSIGNED)
            for i, track in enumerate(live):
                for j in range(len(detections)):
                    S = H @ track.kf.P @ H.T + R[j]
                    r = z[j] - H @ track.kf.x
                    d2 = float(r @ np.linalg.solve(S, r))
                    if d2 <= GATE_CHI2:
                        cost[i, j] = d2
            rows, cols = linear_sum_assignment(cost)
            matched = {int(j): int(i) for i, j in zip(rows, cols) if cost[i, j] < NOT_ASSIGNED}
        c = self.config
        hit = set(matched.values())
        for i, track in enumerate(live):
            if i in hit:
                track.existence += c.hit_gain * (1.0 - track.existence)
                track.last_hit = t_capture
            else:
                track.existence *= c.miss_factor
        for j, i in matched.items():
            live[i].kf.update(z[j], R=R[j])
        for j in range(len(detections)):
            if j not in matched:
                self._start(t_capture, z[j], R[j], ego_speed)
        self._manage(t_capture)

    def _predict(self, track: Track, t: float) -> None:
        dt = t - track.t
        if dt > 0.0:
            track.kf.F, track.kf.Q = _transition(dt, self.config)
            track.kf.predict()
            track.t = t

    def _start(self, t: float, z: np.ndarray, R: np.ndarray, ego_speed: float) -> None:
        kf = KalmanFilter(dim_x=5, dim_z=2)
        kf.H = H
        speed_std = ego_speed / 2.0 + 3.0  # anywhere from standstill to the ego's speed, at about one sigma
        kf.x = np.array([z[0], ego_speed / 2.0, 0.0, z[1], 0.0])
        kf.P = np.diag([R[0, 0], speed_std**2, self.config.acceleration_std**2, R[1, 1], 1.0])
        self._tracks.append(Track(self._next_id, kf, t, t, self.config.initial_existence))
        self._next_id += 1

    def _manage(self, t: float) -> None:
        c = self.config
        for track in self._tracks:
            if track.existence >= c.confirm:
                track.reported = True
            elif track.existence < c.release:
                track.reported = False
        self._tracks = [tr for tr in self._tracks if tr.existence >= c.drop and t - tr.last_hit <= c.timeout_s]

    # --- output -------------------------------------------------------------------------------
    def tracks(self, t: float, *, ego_acceleration: float) -> list[DetectedObject]:
        """The reported tracks predicted to tick ``t`` [s], in the ego frame then: position of the rear face,
        velocity and acceleration relative to the ego (its speed at that tick and ``ego_acceleration``
        [m/s^2]); a track older than ``timeout_s`` is not reported."""
        travel, ego_speed = self._tick(t)
        out = []
        for track in self._tracks:
            if not track.reported or t - track.last_hit > self.config.timeout_s:
                continue
            F, Q = _transition(max(t - track.t, 0.0), self.config)
            x, P = F @ track.kf.x, F @ track.kf.P @ F.T + Q
            std = np.sqrt(np.maximum(np.diag(P), 0.0))
            speed = max(float(x[1]), 0.0)  # every vehicle ahead drives the ego's way, or stands
            out.append(
                DetectedObject(
                    id=track.id,
                    existence_probability=round(track.existence, 6),
                    measurement_time=track.last_hit,
                    position=Vector3(float(x[0]) - travel, float(x[3])),
                    position_std=Vector3(float(std[0]), float(std[3])),
                    velocity=Vector3(speed - ego_speed, float(x[4])),
                    velocity_std=Vector3(float(std[1]), float(std[4])),
                    acceleration=Vector3((float(x[2]) if speed > 0.0 else 0.0) - ego_acceleration, 0.0),
                    acceleration_std=Vector3(float(std[2]), 0.0),
                )
            )
        return out


def nearest_in_path(objects: list[DetectedObject], *, half_width: float) -> DetectedObject | None:
    """The nearest object ahead whose rear face lies within ``half_width`` [m] of the ego's centre line."""
    ahead = [o for o in objects if o.position.x > 0.0 and abs(o.position.y) < half_width]
    return min(ahead, key=lambda o: (o.position.x, o.id)) if ahead else None
