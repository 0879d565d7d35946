"""A protocol case's detection timeline from its trace.jsonl: what the function knew of the target, and when.

Per frame at sim time t [s]: the target's true gap [m] (its ``closed_loop.scripted`` entry), the
function's estimated gap [m] (``closed_loop.estimate.gap_m``) and the detection results that arrived
at t (``closed_loop.arrived``: each ``[capture time t_c (s), gap (m) or null when it saw no target]``).
Drawn as ``detection_timeline.png`` beside the trace, with the FCW / AEB onsets and the impact.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from flowdet_plugin.common.atomic import atomic_write
from flowdet_plugin.common.plotting import plt

TIMELINE_PNG = "detection_timeline.png"


def target_of(params: dict) -> str:
    """The scripted vehicle a case is scored against: ``scripted[0]`` (the parked car) for a cut-out, whose
    params name the lead's speed (``lead_kmh``); ``lead`` for every other family."""
    return "scripted[0]" if "lead_kmh" in params else "lead"


@dataclass(frozen=True, kw_only=True)
class Frame:
    """One frame: time t [s], the target's true gap [m] (None: not on the road), whether it is in the ego's
    lane, the estimated gap [m] (None: no estimate), results that arrived ``[(t_c [s], gap [m] | None)]``,
    and the FCW / AEB / crash flags."""

    t: float
    true_gap_m: float | None
    in_lane: bool
    estimate_m: float | None
    arrived: tuple[tuple[float, float | None], ...]
    fcw: bool
    aeb: bool
    crashed: bool


def frames_of(trace: list[dict], target: str) -> list[Frame]:
    """The timeline of a case's trace records, for the scripted vehicle named ``target``."""
    out = []
    for rec in trace:
        cl = rec["closed_loop"]
        vehicle = next((v for v in cl.get("scripted", []) if v["name"] == target), None)
        estimate = cl.get("estimate")
        out.append(
            Frame(
                t=rec["t"],
                true_gap_m=None if vehicle is None else vehicle["gap_m"],
                in_lane=vehicle is not None and vehicle["lane"] == 0,
                estimate_m=None if not estimate else estimate.get("gap_m"),
                arrived=tuple((tc, gap) for tc, gap in cl.get("arrived", [])),
                fcw=bool(cl.get("fcw")),
                aeb=bool(cl.get("aeb_braking")),
                crashed=bool(cl.get("crashed")),
            )
        )
    return out


def closest_gap_m(frames: list[Frame]) -> float | None:
    """The smallest true gap [m] to the target while it was in the ego's lane (None: never was)."""
    gaps = [f.true_gap_m for f in frames if f.in_lane and f.true_gap_m is not None]
    return round(min(gaps), 3) + 0.0 if gaps else None  # + 0.0: no -0.0


def _onset(frames: list[Frame], flag: str) -> float | None:
    return next((f.t for f in frames if getattr(f, flag)), None)


def plot_timeline(frames: list[Frame], path: Path) -> None:
    """The timeline as a PNG at ``path`` (written atomically): gaps [m] over sim time [s]."""
    nan = float("nan")
    t = [f.t for f in frames]
    fig, ax = plt.subplots(figsize=(10, 3.6))
    in_lane = [f.true_gap_m if f.in_lane and f.true_gap_m is not None else nan for f in frames]
    other = [f.true_gap_m if not f.in_lane and f.true_gap_m is not None else nan for f in frames]
    ax.plot(t, in_lane, color="k", lw=1.6, label="true gap to the target")
    if any(g == g for g in other):
        ax.plot(t, other, color="k", lw=1.0, ls=":", label="true gap (target not in the ego's lane)")
    estimates = [nan if f.estimate_m is None else f.estimate_m for f in frames]
    if any(g == g for g in estimates):
        ax.plot(t, estimates, color="tab:blue", label="estimated gap")
    seen = _plot_results(ax, frames)
    _mark_onsets(ax, frames)
    true_max = max((g for g in (*in_lane, *other) if g == g), default=0.0)
    shown = [g for g in (*(f.estimate_m for f in frames), *(g for _, _, g in seen)) if g is not None]
    top = max([true_max, *(g for g in shown if g <= 1.5 * true_max + 10.0)])  # a wild estimate may run off
    ax.set_ylim(-1.0, max(10.0, top * 1.08))
    ax.set_xlabel("sim time [s]")
    ax.set_ylabel("gap [m]")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)  # beside the plot, never over it
    atomic_write(path, lambda p: fig.savefig(p, dpi=100, bbox_inches="tight", format="png"))
    plt.close(fig)


def _plot_results(ax, frames: list[Frame]) -> list[tuple[float, float, float]]:
    """Each arrived result: the gap it gave from its capture to its arrival, or a cross where it saw no target;
    the (arrival, capture, gap) of those that saw one."""
    nan = float("nan")
    seen = [(f.t, tc, g) for f in frames for tc, g in f.arrived if g is not None]
    blind = [(f.t, tc) for f in frames for tc, g in f.arrived if g is None]
    if seen:  # each result from its capture to its arrival (its delay): one line, broken between results
        xs = [x for arrival, capture, _ in seen for x in (capture, arrival, nan)]
        ys = [y for _, _, gap in seen for y in (gap, gap, nan)]
        ax.plot(xs, ys, color="tab:orange", lw=0.8, alpha=0.5)
        ax.scatter(
            [a for a, _, _ in seen],
            [g for _, _, g in seen],
            s=10,
            color="tab:orange",
            zorder=3,
            label="result arrived (gap it gave; line: since capture)",
        )
    if blind:
        ax.scatter(
            [a for a, _ in blind],
            [0.0] * len(blind),
            s=14,
            marker="x",
            color="tab:purple",
            zorder=3,
            label="result arrived that saw no target",
        )
    if not any(f.arrived for f in frames):
        ax.text(0.01, 0.04, "no detection result arrived", transform=ax.transAxes, color="tab:purple")
    return seen


def _mark_onsets(ax, frames: list[Frame]) -> None:
    """A vertical line at the FCW and AEB onsets and at an impact."""
    for flag, colour, label in (
        ("fcw", "goldenrod", "FCW onset"),
        ("aeb", "tab:red", "AEB onset"),
        ("crashed", "red", "impact"),
    ):
        onset = _onset(frames, flag)
        if onset is not None:
            ax.axvline(
                onset,
                color=colour,
                lw=2 if flag == "crashed" else 1.2,
                ls="-" if flag == "crashed" else "--",
                label=f"{label} ({onset:.2f} s)",
            )
