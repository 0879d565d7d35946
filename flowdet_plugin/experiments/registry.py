"""The experiments by name: each group's config, built from the command line's options, and its run.

A group is one expensive pass shared by the experiments it writes: table3 and table5 share one shadow
run (``shadow.collect``), table4 and fig3 one timing run (``latency.measure``, on the CPU and, where
torch sees one, on the GPU). Every other experiment is its own group. ``flowdet experiment`` builds
every wanted group's config first (a bad option fails before anything runs), then runs them in order.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field

from flowdet_plugin.experiments.config import ClipRef, HybridExperimentConfig
from flowdet_plugin.export.report import write_outputs
from flowdet_plugin.selection.operating_point import Platform

Outputs = list[tuple]  # (name, data, markdown, figures) per experiment written


class ExperimentOptions(BaseModel):
    """What the command line gives ``flowdet experiment`` (None: each experiment's own default)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    scenario: str = Field(default="stop_and_go", description="scenario of the --seed clips")
    seed: list[int] | None = Field(
        default=None, description="held-out seed, repeatable (default: stop_and_go seeds 1 and 2)"
    )
    clip: list[ClipRef] | None = Field(
        default=None,
        description="streaming, forecast, switching: a held-out clip SCENARIO:SEED, repeatable (instead of "
        "--scenario / --seed)",
    )
    frames: int | None = Field(
        default=None, gt=0, description="frames per clip for table3 / table5 (default: the whole scenario)"
    )
    timing_frames: int | None = Field(default=None, gt=0, description="frames timed for table4 / fig3 (default 200)")
    models: list[str] | None = Field(default=None, description="detectors (default: tiny complex)")
    estimators: list[str] | None = Field(
        default=None,
        description="flow estimators (default: dis_ultrafast dis_ultrafast_x0.5 dis_medium farneback ground_truth)",
    )
    variants: list[str] | None = Field(default=None, description="flow-map variants (default: paper minmax calibrated)")
    c_th: float = Field(default=0.5, gt=0.0, le=1.0, description="ODN confidence threshold c_th")
    levels: list[int] | None = Field(default=None, description="stress: vehicle counts (default 20 50 100 200)")
    soak_frames: int | None = Field(default=None, gt=0, description="soak: frames (default 20000)")
    fps: list[float] | None = Field(
        default=None, description="streaming: camera frame rates (default 10 15 30); forecast, switching: one (15)"
    )
    platform: Platform | None = Field(
        default=None, description="streaming, forecast, switching: the latency profile (default measured-here)"
    )
    workers: int | None = Field(
        default=None, ge=1, description="streaming, forecast, switching: clips recorded in parallel (default 2)"
    )
    compute: list[str] | None = Field(
        default=None, description="switching: a compute profile, repeatable (default: steady)"
    )
    scheduler: list[str] | None = Field(
        default=None, description="switching: a scheduler, repeatable (default: fifo and latest)"
    )
    sets: list[str] | None = Field(default=None, description="switching: action sets (default: paper sizes full)")

    def clips(self) -> list[ClipRef] | None:
        """The clips named by ``clip`` or by ``scenario`` + ``seed`` (a ``ValueError`` when both are given)."""
        if self.seed and self.clip:
            raise ValueError("--clip and --seed: give the clips one way (--clip SCENARIO:SEED names the scenario too)")
        if self.clip:
            return list(self.clip)
        return [ClipRef(scenario=self.scenario, seed=s) for s in self.seed] if self.seed else None

    def one_fps(self, name: str) -> dict:
        """``{"fps": f}`` for an experiment that runs at one frame rate (``{}`` when none is given)."""
        if self.fps and len(self.fps) > 1:
            raise ValueError(f"--fps: {name} runs at one frame rate, got {self.fps}")
        return {"fps": self.fps[0]} if self.fps else {}

    def recorded(self) -> dict:
        """The fields that the recording experiments (streaming, forecast, switching) share, as given."""
        given = {"frames": self.frames, "workers": self.workers, "platform": self.platform, "clips": self.clips()}
        return {k: v for k, v in given.items() if v is not None}


def _given(**fields) -> dict:
    return {k: v for k, v in fields.items() if v is not None}


def _shadow_config(o: ExperimentOptions) -> HybridExperimentConfig:
    clips = [ClipRef(scenario=o.scenario, seed=s) for s in o.seed] if o.seed else None
    return HybridExperimentConfig(
        **_given(frames=o.frames, clips=clips, models=o.models, estimators=o.estimators, variants=o.variants),
        c_th=o.c_th,
    )


def _shadow_run(cfg: HybridExperimentConfig, names: list[str]) -> Outputs:
    from flowdet_plugin.experiments import hybrid_tables
    from flowdet_plugin.experiments.scores import score_run
    from flowdet_plugin.experiments.shadow import collect

    tables = {"table3": hybrid_tables.table3, "table5": hybrid_tables.table5}
    run = collect(cfg)
    scores = score_run(run)
    return [(name, *tables[name](run, scores)) for name in names]


def _timing_config(o: ExperimentOptions):
    from flowdet_plugin.experiments.latency import LatencyConfig

    return LatencyConfig(clip=_shadow_config(o).clips[0], c_th=o.c_th, **_given(frames=o.timing_frames))


def _timing_run(cfg, names: list[str]) -> Outputs:
    import torch

    from flowdet_plugin.experiments import latency

    figures = {"table4": latency.table4, "fig3": latency.fig3}
    devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
    measurements = [latency.measure(cfg, d) for d in devices]
    return [(name, *figures[name](cfg, measurements)) for name in names]


def _vsweep_config(o: ExperimentOptions):
    from flowdet_plugin.experiments.vsweep import VSweepConfig

    clip = {"clip": ClipRef(scenario=o.scenario, seed=o.seed[0])} if o.seed else {}
    return VSweepConfig(**clip, frames=o.frames)


def _stress_config(o: ExperimentOptions):
    from flowdet_plugin.experiments.stress import StressConfig

    return StressConfig(**_given(levels=o.levels, frames=o.frames))


def _soak_config(o: ExperimentOptions):
    from flowdet_plugin.experiments.stress import SoakConfig

    return SoakConfig(**_given(frames=o.soak_frames))


def _streaming_config(o: ExperimentOptions):
    from flowdet_plugin.experiments.streaming import StreamingConfig

    return StreamingConfig(**o.recorded(), **_given(fps=o.fps))


def _forecast_config(o: ExperimentOptions):
    from flowdet_plugin.experiments.forecasting import ForecastConfig

    return ForecastConfig(**o.recorded(), **o.one_fps("forecast"))


def _switching_config(o: ExperimentOptions):
    from flowdet_plugin.experiments.switching import SwitchingConfig

    extra = _given(computes=o.compute, schedulers=o.scheduler, sets=o.sets)
    return SwitchingConfig(**o.recorded(), **extra, **o.one_fps("switching"))


def _single(module: str, function: str) -> Callable:
    """The run of a one-experiment group: ``module.function(cfg)`` -> (data, markdown, figures)."""

    def run(cfg, names: list[str]) -> Outputs:
        from importlib import import_module

        return [(names[0], *getattr(import_module(f"flowdet_plugin.experiments.{module}"), function)(cfg))]

    return run


@dataclass(frozen=True)
class ExperimentGroup:
    """Experiments that one pass writes: ``config(options)`` builds the pass's config, ``run(cfg, names)``
    runs it and gives each wanted name's outputs."""

    names: tuple[str, ...]
    config: Callable[[ExperimentOptions], BaseModel]
    run: Callable[[BaseModel, list[str]], Outputs]


GROUPS = (
    ExperimentGroup(("table3", "table5"), _shadow_config, _shadow_run),
    ExperimentGroup(("table4", "fig3"), _timing_config, _timing_run),
    ExperimentGroup(("vsweep",), _vsweep_config, _single("vsweep", "vsweep")),
    ExperimentGroup(("stress",), _stress_config, _single("stress", "stress")),
    ExperimentGroup(("soak",), _soak_config, _single("stress", "soak")),
    ExperimentGroup(("streaming",), _streaming_config, _single("streaming", "streaming")),
    ExperimentGroup(("forecast",), _forecast_config, _single("forecasting", "forecast")),
    ExperimentGroup(("switching",), _switching_config, _single("switching", "switching")),
)
EXPERIMENTS = tuple(name for group in GROUPS for name in group.names)
ALL = ("table3", "table5", "table4", "fig3", "vsweep")  # `all`: the paper's; the others only by name


def wanted_experiments(names: list[str]) -> list[str]:
    """``names`` with 'all' expanded, in order, each once; a ``ValueError`` naming any unknown one."""
    wanted = list(dict.fromkeys([*(ALL if "all" in names else ()), *(n for n in names if n != "all")]))
    unknown = [n for n in wanted if n not in EXPERIMENTS]
    if unknown:
        raise ValueError(f"experiment: unknown {unknown}; choose from {', '.join(EXPERIMENTS)} or all")
    return wanted


def planned(names: list[str], options: ExperimentOptions) -> list[tuple[ExperimentGroup, BaseModel, list[str]]]:
    """Each group that ``names`` wants (in ``GROUPS``'s order), with its config and the names it writes."""
    wanted = wanted_experiments(names)
    plan = []
    for group in GROUPS:
        mine = [n for n in wanted if n in group.names]
        if mine:
            plan.append((group, group.config(options), mine))
    return plan


def run_planned(plan: list[tuple[ExperimentGroup, BaseModel, list[str]]], out: Path) -> list[Path]:
    """Run a ``planned`` list, writing each experiment's JSON / Markdown / PNGs into ``out``; the paths."""
    written: list[Path] = []
    for group, cfg, names in plan:
        for name, data, markdown, figures in group.run(cfg, names):
            written += write_outputs(out, name, data, markdown=markdown, figures=figures)
    return written
