"""The ego camera of any highway-env environment: stable vehicle ids, rendering and ground truth.

highway-env vehicles have no ids and can be replaced at any time (docs/design.md §3), so each vehicle
object gets a track id the first time it is seen, with a height and colour drawn from a seeded
generator; length and width are read from the instance and the category follows the length. The
env itself is not modified. Regimes are labelled causally (a running env has no look-ahead): a
frame is ``transition`` if its speed is between the thresholds or the raw regime changed within
the last second.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from flowdet_plugin.sources.frames import assemble_frame
from flowdet_plugin.sources.regimes import CHANGE_MARGIN, raw_regime
from flowdet_plugin.types import Frame, Regime, SimSnapshot
from renderers import CameraRig, make_renderer
from scenarios.highway_state import ego_state, vehicle_state
from scenarios.road_geometry import extract_road_geometry
from scenarios.vehicle_models import sample_colour, sample_model

DEFAULT_RIG = CameraRig(width=640, height=384, hfov_deg=70.0, mount=(1.0, 0.0, 1.4), pitch_deg=2.0, near=0.3, far=250.0)
ROAD_REACH_M = 3000.0  # road drawn this far around the ego's start [m]


class CausalRegimes:
    """Regime of each new frame from the ego speeds seen so far [m/s] at ``fps``."""

    def __init__(self, fps: float) -> None:
        self._recent: deque[Regime] = deque(maxlen=max(1, int(round(CHANGE_MARGIN * fps))) + 1)

    def __call__(self, speed: float) -> Regime:
        raw = raw_regime(speed)
        self._recent.append(raw)
        return raw if all(r == raw for r in self._recent) else Regime.TRANSITION


def category_of(vehicle) -> str:
    """car / truck / bus from the instance's length [m] (highway-env's own vehicles are 5 m cars)."""
    length = float(vehicle.LENGTH)
    return "car" if length < 7.0 else "truck" if length < 11.0 else "bus"


class EnvCamera:
    """Renders Frames of a highway-env env's current state (``core`` = ``env.unwrapped``)."""

    def __init__(self, core, rig: CameraRig = DEFAULT_RIG, seed: int = 0, *, renderer: str = "tiny") -> None:
        self.core, self.rig = core, rig
        self._rng = np.random.default_rng([seed, 6021])
        self._identities: dict[
            int, tuple[int, object, tuple[float, float, float], object]
        ] = {}  # id(vehicle) -> (track id, model, colour, vehicle)
        self._next_id = 0
        x, y = core.vehicle.position
        region = (x - ROAD_REACH_M, y - ROAD_REACH_M, x + ROAD_REACH_M, y + ROAD_REACH_M)
        self.renderer = make_renderer(renderer, extract_road_geometry(core.road.network, region), rig)

    def _identity(self, vehicle) -> tuple[int, object, tuple[float, float, float]]:
        entry = self._identities.get(id(vehicle))
        if entry is None or entry[3] is not vehicle:  # a new object (ids of dead objects can be reused)
            entry = (
                self._next_id,
                sample_model(self._rng, {category_of(vehicle): 1.0}),
                sample_colour(self._rng),
                vehicle,
            )
            self._identities[id(vehicle)] = entry
            self._next_id += 1
        return entry[:3]

    def snapshot(self, tick: int, t: float) -> SimSnapshot:
        """World-frame state (pybullet axes, docs/design.md §3) of the ego and every other vehicle."""
        ego = self.core.vehicle
        vehicles = []
        for v in self.core.road.vehicles:
            if v is ego:
                continue
            track_id, model, colour = self._identity(v)
            vehicles.append(
                vehicle_state(v, track_id, model, colour=colour, length=float(v.LENGTH), width=float(v.WIDTH))
            )
        alive = {id(v) for v in self.core.road.vehicles}
        for key in [k for k in self._identities if k not in alive]:  # vehicles the env removed
            del self._identities[key]
        return SimSnapshot(tick=tick, t=t, ego=ego_state(ego), vehicles=tuple(vehicles))

    def frame(self, index: int, t: float, regime: Regime, *, scenario: str = "env", seed: int = 0) -> Frame:
        """Render the current state as frame ``index`` at sim time ``t`` [s] with its ground truth."""
        snap = self.snapshot(index, t)
        return assemble_frame(self.renderer.render(snap), snap, index, scenario=scenario, seed=seed, regime=regime)

    def close(self) -> None:
        """Closes the renderer."""
        self.renderer.close()
