"""Traffic vehicle behaviour: highway-env's IDM/MOBIL driver that can also come to a real stop."""

from __future__ import annotations

from highway_env.vehicle.behavior import IDMVehicle


class ProfiledIDMVehicle(IDMVehicle):
    """IDMVehicle whose target speed may be zero (a jam).

    Plain IDM divides by the target speed and, with a target of 0, oscillates around zero. Here a
    target below ``HOLD_SPEED`` brakes as IDM says while faster than ``HOLD_SPEED``, then decays
    the speed exponentially to exactly 0 (never reversing): a driver holding the brake.
    """

    HOLD_SPEED = 0.5  # [m/s]
    HOLD_GAIN = 2.0  # [1/s] exponential decay rate of the speed while holding

    def act(self, action=None) -> None:
        """IDM/MOBIL's action; with a target speed of 0 it never accelerates, and below ``HOLD_SPEED`` it decays
        the speed to 0 (holding the brake)."""
        super().act(action)
        if self.target_speed < 0.05:
            if self.speed > self.HOLD_SPEED:
                self.action["acceleration"] = min(self.action["acceleration"], 0.0)
            else:
                self.action["acceleration"] = -self.HOLD_GAIN * self.speed


class ScriptedLeadVehicle(IDMVehicle):
    """A vehicle that holds its lane (or its heading) and tracks ``scripted_speed`` [m/s] within fixed limits.

    IDM would soften the braking (and MOBIL would change lanes); a scripted lead brakes as hard as
    its scenario says, whatever follows it. The speed reaches 0 and stays there (never reverses).
    """

    SPEED_GAIN = 2.0  # [1/s] proportional gain on the speed error

    def __init__(
        self,
        road,
        position,
        heading: float = 0.0,
        speed: float = 0.0,
        *,
        max_acceleration: float = 2.0,
        max_deceleration: float = 6.0,
    ) -> None:
        super().__init__(road, position, heading, speed, enable_lane_change=False)
        self.max_acceleration, self.max_deceleration = float(max_acceleration), float(max_deceleration)
        self.scripted_speed = float(speed)
        self.hold_heading = False  # True: drive straight on (an offset from the lane centre is kept, straight lanes)

    def act(self, action=None) -> None:
        """Lane keeping (or a fixed heading), bounded acceleration towards ``scripted_speed``; nothing once crashed."""
        super().act(action)  # steering: lane keeping (to its target lane: a scripted lane change)
        if self.crashed:
            return
        if self.hold_heading:
            self.action["steering"] = 0.0
        accel = self.SPEED_GAIN * (self.scripted_speed - self.speed)
        if self.scripted_speed < 0.05 and self.speed < 1.0:
            accel = -self.SPEED_GAIN * self.speed  # hold the brake: decay to exactly 0
        self.action["acceleration"] = float(min(max(accel, -self.max_deceleration), self.max_acceleration))
