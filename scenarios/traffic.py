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
        super().act(action)
        if self.target_speed < 0.05:
            if self.speed > self.HOLD_SPEED:
                self.action["acceleration"] = min(self.action["acceleration"], 0.0)
            else:
                self.action["acceleration"] = -self.HOLD_GAIN * self.speed
