"""highway-env vehicles -> the renderer's world state (docs/design.md §3): the one place the axes flip.

highway-env is 2-D with +y to the right of travel; pybullet's world is right-handed and z-up, so
(x, y) -> (x, -y), velocities likewise, and yaw = -heading (wrapped to [-pi, pi)).
"""

from __future__ import annotations

from highway_env.utils import wrap_to_pi

from flowdet_plugin.types import EgoState, VehicleState


def ego_state(vehicle) -> EgoState:
    """The ego's position [m], speed [m/s] and yaw [rad] in world axes."""
    return EgoState(
        x=float(vehicle.position[0]),
        y=float(-vehicle.position[1]),
        speed=float(vehicle.speed),
        yaw=float(-wrap_to_pi(vehicle.heading)),
    )


def vehicle_state(
    vehicle, track_id: int, model, *, colour: tuple[float, float, float], length: float, width: float
) -> VehicleState:
    """A traffic vehicle in world axes, with its stable id, body ``model`` (category, name, height [m]) and size [m]."""
    vx, vy = vehicle.velocity
    return VehicleState(
        track_id=track_id,
        category=model.category,
        model=model.name,
        colour=colour,
        x=float(vehicle.position[0]),
        y=float(-vehicle.position[1]),
        yaw=float(-wrap_to_pi(vehicle.heading)),
        speed=float(vehicle.speed),
        velocity=(float(vx), float(-vy)),
        length=length,
        width=width,
        height=model.height,
    )
