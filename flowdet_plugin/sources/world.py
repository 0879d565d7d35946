"""A scenario's world: the highway-env simulation and the renderer, ticked on demand.

``ScenarioWorld`` is the world half of every rendered source (docs/design.md §1): a recorded clip steps it
with the scenario's speed profile (``SimulatedClip.ticks``), a closed loop with a controller's control
(``ScenarioEnv``: a target speed; ``closedloop/runner.py``: an acceleration). Each ``tick`` is the current state,
rendered with its ground truth when asked, and the ground-truth facts a closed loop records beside
it (``Tick.truth``: the ego's true leader, the scripted vehicles and whether it crashed); nothing in it depends on the
process it runs in, so a second process can run it (``sources/render_process.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from flowdet_plugin.common.stage_clock import StageClock
from flowdet_plugin.types import GroundTruthObject, SimSnapshot
from renderers import Lighting, RenderOutput, make_renderer
from scenarios.simulation import EgoControl, ScenarioSimulation
from scenarios.spec import ScenarioSpec


@dataclass(kw_only=True)
class Tick:
    """One simulation tick as the world produces it: its state and, when the tick is drawn, the render,
    the scenario's extras, the ground truth and the renderer's body count. Sent between processes as is."""

    index: int
    snap: SimSnapshot
    out: RenderOutput | None = None
    extras: dict | None = None
    objects: list[GroundTruthObject] | None = None
    body_count: int = 0
    truth: dict = field(default_factory=dict)  # leader: (gap [m], speed [m/s]) or None; crashed: bool; scripted
    seconds: dict[str, float] = field(default_factory=dict)  # [s] per world stage since the previous tick


def lighting(spec: ScenarioSpec) -> Lighting:
    """The renderer's lighting from the scenario's sensor section."""
    return Lighting(**spec.sensor.lighting.model_dump())


class ScenarioWorld:
    """``spec`` simulated with ``seed`` and drawn by the renderer ``renderer`` through ``maker`` (a FrameMaker)."""

    def __init__(self, spec: ScenarioSpec, seed: int, maker, *, renderer: str = "tiny") -> None:
        self.maker = maker
        self.clock = StageClock()
        with self.clock("setup"):
            self.sim = ScenarioSimulation(spec, seed)
            try:
                self.renderer = make_renderer(renderer, self.sim.road_geometry, maker.rig, lighting=lighting(spec))
            except Exception:
                self.sim.close()
                raise

    def tick(self, index: int, draw: bool = True, ground_truth: bool = True) -> Tick:
        """The current state as tick ``index``; rendered when ``draw``, with its ground truth when
        ``ground_truth`` too (else ``objects`` stays None and whoever finishes the frame extracts it)."""
        snap = self.sim.snapshot()
        truth = {
            "leader": self.sim.leader(),
            "crashed": bool(self.sim.ego.crashed),
            "ego_lane": int(self.sim.ego.lane_index[2]),
            "scripted": self.sim.scripted_states(),
        }
        tick = Tick(index=index, snap=snap, truth=truth)
        if draw:
            with self.clock("render"):
                tick.out, tick.extras = self.maker.render(self.renderer, self.sim, snap)
            if ground_truth:
                with self.clock("ground_truth"):
                    tick.objects = self.maker.ground_truth(tick.out, snap)
            tick.body_count = self.renderer.body_count
        tick.seconds, self.clock = dict(self.clock.seconds), StageClock()
        return tick

    def step(self, control: EgoControl | None = None) -> None:
        """One tick of 1/fps s: the scenario's speed profile, or a controller's ``EgoControl``."""
        with self.clock("simulation"):
            self.sim.step(control)

    def close(self) -> None:
        """Closes the renderer and the simulation."""
        self.renderer.close()
        self.sim.close()
