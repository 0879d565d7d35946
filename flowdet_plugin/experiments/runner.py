"""``flowdet experiment NAME...``: run the named experiments, sharing the expensive passes.

table3 and table5 share one shadow run (``shadow.collect``); table4 and fig3 share one timing run
(``latency.measure``, on the CPU and, where torch sees one, on the GPU); vsweep replays the
selection over a range of V (``vsweep.py``); streaming scores both schedulers at several frame
rates against the timely ceiling (``streaming.py``).
"""

from __future__ import annotations

from pathlib import Path

import torch

from flowdet_plugin.experiments import hybrid_tables, latency
from flowdet_plugin.experiments.config import HybridExperimentConfig
from flowdet_plugin.export.report import write_outputs

SHADOW_EXPERIMENTS = {"table3": hybrid_tables.table3, "table5": hybrid_tables.table5}
TIMING_EXPERIMENTS = {"table4": latency.table4, "fig3": latency.fig3}
EXPERIMENTS = (
    *SHADOW_EXPERIMENTS,
    *TIMING_EXPERIMENTS,
    "vsweep",
    "stress",
    "soak",
    "streaming",
    "forecast",
    "switching",
)
ALL = (
    *SHADOW_EXPERIMENTS,
    *TIMING_EXPERIMENTS,
    "vsweep",
)  # `all`: the paper's experiments (stress, soak, streaming, forecast and switching only by name)


def wanted_experiments(names: list[str]) -> list[str]:
    """``names`` with 'all' expanded, in order, each once; a ``ValueError`` naming any unknown one."""
    wanted = list(dict.fromkeys([*(ALL if "all" in names else ()), *(n for n in names if n != "all")]))
    unknown = [n for n in wanted if n not in EXPERIMENTS]
    if unknown:
        raise ValueError(f"experiment: unknown {unknown}; choose from {', '.join(EXPERIMENTS)} or all")
    return wanted


def run_experiments(
    names: list[str],
    out: Path,
    shadow_cfg: HybridExperimentConfig,
    timing_cfg: latency.LatencyConfig,
    vsweep_cfg=None,
    stress_cfg=None,
    soak_cfg=None,
    streaming_cfg=None,
    forecast_cfg=None,
    switching_cfg=None,
) -> list[Path]:
    """Run ``names`` (or 'all'), write each one's JSON / Markdown / PNGs into ``out``; the paths written."""
    wanted = wanted_experiments(names)
    written: list[Path] = []
    if any(n in SHADOW_EXPERIMENTS for n in wanted):
        from flowdet_plugin.experiments.scores import score_run
        from flowdet_plugin.experiments.shadow import collect

        run = collect(shadow_cfg)
        scores = score_run(run)
        for name in (n for n in wanted if n in SHADOW_EXPERIMENTS):
            written += write_outputs(out, name, *SHADOW_EXPERIMENTS[name](run, scores))
    if any(n in TIMING_EXPERIMENTS for n in wanted):
        devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
        measurements = [latency.measure(timing_cfg, d) for d in devices]
        for name in (n for n in wanted if n in TIMING_EXPERIMENTS):
            written += write_outputs(out, name, *TIMING_EXPERIMENTS[name](timing_cfg, measurements))
    if "vsweep" in wanted:
        from flowdet_plugin.experiments.vsweep import VSweepConfig, vsweep

        written += write_outputs(out, "vsweep", *vsweep(vsweep_cfg or VSweepConfig()))
    if "stress" in wanted:
        from flowdet_plugin.experiments.stress import StressConfig, stress

        written += write_outputs(out, "stress", *stress(stress_cfg or StressConfig()))
    if "soak" in wanted:
        from flowdet_plugin.experiments.stress import SoakConfig, soak

        written += write_outputs(out, "soak", *soak(soak_cfg or SoakConfig()))
    if "streaming" in wanted:
        from flowdet_plugin.experiments.streaming import StreamingConfig, streaming

        written += write_outputs(out, "streaming", *streaming(streaming_cfg or StreamingConfig()))
    if "forecast" in wanted:
        from flowdet_plugin.experiments.forecasting import ForecastConfig, forecast

        written += write_outputs(out, "forecast", *forecast(forecast_cfg or ForecastConfig()))
    if "switching" in wanted:
        from flowdet_plugin.experiments.switching import SwitchingConfig, switching

        written += write_outputs(out, "switching", *switching(switching_cfg or SwitchingConfig()))
    return written
