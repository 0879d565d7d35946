"""``flowdet experiment switching``: does switching pay off under sAP once the actions differ in what they see and
when, and the utility knows time?

Per held-out clip (at one frame rate): one recording of every action of the ``full`` set plus the
threshold control (ODN alone at c_th / (1 + e)), each with its boxes' image motion. Then under each
scheduler and compute profile (``scenarios/compute.py``: steady, bursty, throttled), for each action
set (``paper``, ``sizes``, ``full``: views of the one recording), every action alone and ``lyapunov``
with the paper's utility (detections), the timely one (``lyapunov_timely``) and the function-aware one
(``lyapunov_function``: in a replay it knows the ego's speed, no tracked lead) are replayed, and each
replay is scored as the consumer gives its results: no forecast, the flow forecast and the Kalman
tracker (``forecast/consumer.py``). Beside them: the timely ceiling of each set and the threshold
control.

Writes switching.json (every number per clip), switching.md (means over the clips: sAP50 overall and
per regime, the best fixed action, the margin, timely recall and precision while stopped, Q, the
fraction of the ceiling) and switching_shares.png (which action each policy runs in which regime).
"""

from __future__ import annotations

import functools

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from flowdet_plugin.common.plotting import plt
from flowdet_plugin.experiments.config import ClipRef
from flowdet_plugin.experiments.forecasting import forecast_scores
from flowdet_plugin.experiments.parallel import run_tasks
from flowdet_plugin.experiments.streaming import REGIMES, mean_over
from flowdet_plugin.export.report import fmt, markdown_table
from flowdet_plugin.forecast.consumer import CONSUMER_FLOW, ForecasterName, ForecastSettings
from flowdet_plugin.replays.recording import record_clip
from flowdet_plugin.replays.scoring import ceiling_of, outcome_tables, replay_records
from flowdet_plugin.scoring.records import score_summary
from flowdet_plugin.selection.action_sets import ACTION_SETS, ActionSetName, action_set
from flowdet_plugin.selection.config import default_V
from flowdet_plugin.selection.controls import UNIFORM_C_TH, odn_action
from flowdet_plugin.selection.operating_point import Platform, operating_setup
from flowdet_plugin.selection.replay import with_actions
from flowdet_plugin.selection.schedulers import SchedulerName
from scenarios.catalogue import load_scenario
from scenarios.compute import ComputeName, compute_of

TASK = "flowdet_plugin.experiments.switching:clip_task"
CONTROL = "odn_uniform"
RULES = ("lyapunov", "lyapunov_timely", "lyapunov_function")
DEFAULT_V = {rule: default_V(rule) for rule in RULES}  # each rule at its own tuned V


def target_clips() -> list[ClipRef]:
    """The held-out clips of issue 16's targets: stop_and_go 1-5, cruise 2, jam 1, dense_traffic 5."""
    return [
        *(ClipRef(scenario="stop_and_go", seed=s) for s in range(1, 6)),
        ClipRef(scenario="cruise", seed=2),
        ClipRef(scenario="jam", seed=1),
        ClipRef(scenario="dense_traffic", seed=5),
    ]


class SwitchingConfig(BaseModel):
    """What ``flowdet experiment switching`` records and replays (held-out seeds only)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    clips: list[ClipRef] = Field(default_factory=target_clips, min_length=1)
    fps: float = Field(default=15.0, gt=0.0, le=120.0)
    schedulers: list[SchedulerName] = Field(default_factory=lambda: ["fifo", "latest"], min_length=1)
    computes: list[ComputeName] = Field(
        default_factory=lambda: ["steady"], min_length=1, description="compute profiles (scenarios/compute.py)"
    )
    sets: list[ActionSetName] = Field(default_factory=lambda: list(ACTION_SETS), min_length=1)
    forecasters: list[ForecasterName] = Field(default_factory=lambda: ["none", "flow", "kalman"], min_length=1)
    V: dict[str, float] = Field(default_factory=lambda: dict(DEFAULT_V), description="V per rule")
    frames: int | None = Field(default=None, gt=1, description="frames per clip (default: the whole scenario)")
    platform: Platform = "measured-here"
    queue_capacity: float | None = Field(default=300.0, gt=0.0)
    c_th: float = Field(default=0.5, gt=0.0, le=1.0)
    workers: int = Field(default=2, ge=1)

    @field_validator("V")
    @classmethod
    def _every_rule(cls, v: dict[str, float]) -> dict[str, float]:
        if set(v) != set(RULES) or min(v.values()) < 0:
            raise ValueError(f"V: expected a V >= 0 for each of {', '.join(RULES)}, got {v}")
        return v


def conditions(cfg: SwitchingConfig) -> list[tuple[str, SchedulerName, ComputeName]]:
    """(key, scheduler, compute profile) of every condition a clip is replayed under."""
    return [(f"{sch}, {comp}", sch, comp) for sch in cfg.schedulers for comp in cfg.computes]


def _policy_metrics(view, records, dets, *, gt, fps: float, forecasters, names: list[str]) -> dict:
    """One replay's numbers: per forecaster sAP50 and timely scores per regime; the queue; action shares."""
    processed = [r for r in records if r["decision"]["available_t"] is not None]
    shares = {}
    for regime in ("overall", *REGIMES):
        mine = [r for r in processed if regime == "overall" or r["regime"] == regime]
        if mine:
            chosen = [r["decision"]["action"] for r in mine]
            shares[regime] = {a: round(chosen.count(a) / len(chosen), 4) for a in names if a in chosen}
    q = np.array([r["decision"]["backlog_after"] for r in records])
    as_computed = score_summary(records)["timely"]["found"]  # what the ceiling bounds; each forecast rescores records
    return {
        "forecast": {
            kind: forecast_scores(
                view, records, dets, gt=gt, fps=fps, settings=ForecastSettings(kind=kind), names=names
            )
            for kind in forecasters
        },
        "timely_found": as_computed,
        "Q_mean": round(float(q.mean()), 3),
        "Q_max": round(float(q.max()), 3),
        "skipped_frames": len(records) - len(processed),
        "shares": shares,
    }


def clip_task(params: dict, out: str) -> dict:
    """One clip: every set x condition x policy x forecaster, the ceilings and the control (a pool worker's task).
    The clip is recorded once, with the actions of the chosen sets (and the control) only."""
    cfg = SwitchingConfig(**params["config"])
    clip = ClipRef(**params["clip"])
    spec = load_scenario(clip.scenario).with_overrides(camera={"fps": cfg.fps})
    setup = operating_setup(cfg.fps, platform=cfg.platform, actions="full")
    every, profile, point = setup.selection, setup.profile, setup.point
    used = {a.name for set_name in cfg.sets for a in action_set(set_name)}
    full = every.model_copy(update={"actions": [a for a in every.actions if a.name in used]})  # what the sets need
    control = odn_action(every.actions, UNIFORM_C_TH).model_copy(update={"name": CONTROL})
    recorded, gt = record_clip(
        spec,
        clip.seed,
        cfg.frames,
        selection=full.model_copy(update={"actions": [*full.actions, control]}),
        c_th=cfg.c_th,
        motion_flow=CONSUMER_FLOW,
    )
    result = {"clip": params["clip"], "operating_point": point.model_dump(), "by": {}}
    for key, scheduler, compute in conditions(cfg):
        profiled = compute_of(compute)
        slowdown = None if profiled.steady else profiled.slowdown
        replayed = functools.partial(
            replay_records, capacity=cfg.queue_capacity, fps=cfg.fps, scheduler=scheduler, slowdown=slowdown
        )
        fixed = _fixed_actions(cfg, (recorded, gt), full=full, control=control, profile=profile, replayed=replayed)
        sets = _action_sets(
            cfg, (recorded, gt), full=full, profile=profile, replayed=replayed, condition=(scheduler, slowdown)
        )
        result["by"][key] = {"sets": sets, "fixed": fixed}
    return result


def _fixed_actions(cfg: SwitchingConfig, recording: tuple, *, full, control, profile, replayed) -> dict:
    """Every recorded action alone and the threshold control (costed as ODN), under one condition (``replayed``:
    ``replay_records`` with the condition's scheduler and compute)."""
    recorded, gt = recording
    names = [a.name for a in full.actions]
    control_profile = profile.model_copy(
        update={
            "base_ms": {**profile.base_ms, CONTROL: profile.base_ms["odn"]},
            "per_candidate_ms": {**profile.per_candidate_ms, CONTROL: profile.per_candidate_ms.get("odn", 0.0)},
        }
    )
    fixed = {}
    for position, name in enumerate([*names, CONTROL]):
        view = with_actions(recorded, [position])
        single = full.model_copy(update={"actions": [control if name == CONTROL else full.actions[position]]})
        _, records, dets = replayed(view, single, name, profile=control_profile)
        fixed[name] = _policy_metrics(
            view, records, dets, gt=gt, fps=cfg.fps, forecasters=cfg.forecasters, names=[name]
        )
    return fixed


def _action_sets(cfg: SwitchingConfig, recording: tuple, *, full, profile, replayed, condition: tuple) -> dict:
    """Each set's timely ceiling and every rule over it, under one condition (``condition``: its scheduler and
    slowdown; ``replayed``: ``replay_records`` with them)."""
    recorded, gt = recording
    scheduler, slowdown = condition
    names = [a.name for a in full.actions]
    sets = {}
    for set_name in cfg.sets:
        members = [a.name for a in action_set(set_name)]
        indices = [names.index(n) for n in members]
        view = with_actions(recorded, indices)
        selection = full.model_copy(update={"actions": [full.actions[i] for i in indices]})
        costs, _ = outcome_tables(view, profile, selection, slowdown=slowdown)
        ceiling = ceiling_of(view, selection, costs, scheduler=scheduler, fps=cfg.fps, capacity=cfg.queue_capacity)
        rules = {}
        for rule in RULES:
            _, records, dets = replayed(view, selection.with_V(cfg.V[rule]), rule, profile=profile)
            rules[rule] = _policy_metrics(
                view, records, dets, gt=gt, fps=cfg.fps, forecasters=cfg.forecasters, names=members
            )
        sets[set_name] = {"ceiling": ceiling.to_record(), "rules": rules}
    return sets


def switching(cfg: SwitchingConfig) -> tuple[dict, str, dict]:
    """Run every clip (in parallel) and gather the tables and the figure."""
    for clip in cfg.clips:
        load_scenario(clip.scenario)  # a bad name fails before the long pass
    tasks = [
        (f"{c.scenario}_s{c.seed}", {"task": TASK, "config": cfg.model_dump(), "clip": c.model_dump()}, "")
        for c in cfg.clips
    ]
    done = run_tasks("switching", tasks, cfg.workers)
    runs = [done[key] for key, _, _ in tasks]
    return outputs_of(cfg, runs)


def outputs_of(cfg: SwitchingConfig, runs: list[dict]) -> tuple[dict, str, dict]:
    """switching.json's content, the Markdown and the figure from the per-clip results (redrawn without rerunning)."""
    data = {"config": cfg.model_dump(), "runs": runs, "pooled": pooled(cfg, runs)}
    return data, markdown(cfg, data["pooled"]), {"shares": shares_figure(cfg, data["pooled"])}


def _mean_metrics(per: list[dict], forecasters) -> dict:
    """Means over clips of one policy's metrics (sAP and timely per forecaster and regime; Q; shares)."""
    out = {"forecast": {}}
    for kind in forecasters:
        out["forecast"][kind] = {
            regime: {
                k: mean_over([p["forecast"][kind][regime][k] for p in per if regime in p["forecast"][kind]])
                for k in ("sAP50", "timely_recall", "timely_precision")
            }
            for regime in ("overall", *REGIMES)
            if any(regime in p["forecast"][kind] for p in per)
        }
    out["timely_found"] = sum(p["timely_found"] for p in per)
    out["Q_mean"] = mean_over([p["Q_mean"] for p in per])
    out["Q_max"] = max(p["Q_max"] for p in per)
    out["skipped_frames"] = sum(p["skipped_frames"] for p in per)
    names = sorted({a for p in per for s in p["shares"].values() for a in s})
    out["shares"] = {  # over the clips that have the regime
        regime: {a: mean_over([p["shares"][regime].get(a, 0.0) for p in per if regime in p["shares"]]) for a in names}
        for regime in ("overall", *REGIMES)
        if any(regime in p["shares"] for p in per)
    }
    return out


def pooled(cfg: SwitchingConfig, runs: list[dict]) -> dict:
    """Per condition (scheduler, compute): each fixed action's and each set's rules' means over the clips, the best
    fixed action per forecaster, and each set's ceiling summed over the clips."""
    out: dict = {}
    for key, _, _ in conditions(cfg):
        mine = [r["by"][key] for r in runs]
        fixed = {name: _mean_metrics([m["fixed"][name] for m in mine], cfg.forecasters) for name in mine[0]["fixed"]}
        sets = {}
        for set_name in cfg.sets:
            upper = sum(m["sets"][set_name]["ceiling"]["upper"] for m in mine)
            members = [a.name for a in action_set(set_name)]
            rules = {
                rule: _mean_metrics([m["sets"][set_name]["rules"][rule] for m in mine], cfg.forecasters)
                for rule in RULES
            }
            for rule in rules.values():
                rule["of_ceiling"] = round(rule["timely_found"] / upper, 4) if upper else None
            best = {
                kind: max(members, key=lambda n: (fixed[n]["forecast"][kind]["overall"]["sAP50"] or 0.0, n))
                for kind in cfg.forecasters
            }
            sets[set_name] = {
                "ceiling": {
                    "upper": round(upper, 1),
                    "achieved": round(sum(m["sets"][set_name]["ceiling"]["achieved"] for m in mine), 1),
                },
                "best_fixed": best,
                "fixed_of_ceiling": {n: round(fixed[n]["timely_found"] / upper, 4) if upper else None for n in members},
                "rules": rules,
            }
        out[key] = {"fixed": fixed, "sets": sets}
    return out


def _sap(metrics: dict, kind: str, regime: str = "overall") -> float | None:
    return metrics["forecast"][kind].get(regime, {}).get("sAP50")


def markdown(cfg: SwitchingConfig, data: dict) -> str:
    """switching.md: per condition, sAP50 tables per forecaster, each rule against its set's best fixed action,
    and the timely ceilings."""
    clips = ", ".join(f"{c.scenario} seed {c.seed}" for c in cfg.clips)
    lines = [
        "# Switching over actions that differ in what they see and when",
        "",
        f"Held-out clips: {clips}; {cfg.fps:g} fps, platform {cfg.platform} (scale follows the camera), V: "
        + ", ".join(f"{rule} {v:g}" for rule, v in cfg.V.items())
        + "; "
        f"c_th {cfg.c_th:g}. Each cell: the mean over the clips. `{CONTROL}`: ODN alone at c_th / (1 + e) = "
        f"{UNIFORM_C_TH:.3f} (the control for Hybrid's lower thresholds). Forecast: the consumer's (none, flow, "
        "kalman), charged after a result arrives, never to the detector's queue.",
    ]
    for key, entry in data.items():
        scheduler, compute = key.split(", ")
        lines += ["", f"## Scheduler `{scheduler}`, compute `{compute}`"]
        for kind in cfg.forecasters:
            lines += ["", f"### sAP50, forecast `{kind}`", "", _sap_table(entry, kind)]
        lines += [
            "",
            "### Against the best fixed action of the set (sAP50 points: rule - best fixed)",
            "",
            _margin_table(entry, cfg.forecasters),
        ]
        ceilings = "; ".join(
            f"{n}: bound {s['ceiling']['upper']:.0f}, a real schedule {s['ceiling']['achieved']:.0f}, fixed actions "
            + ", ".join(f"{a} {fmt(v)}" for a, v in s["fixed_of_ceiling"].items())
            for n, s in entry["sets"].items()
        )
        lines += ["", f"Timely ceiling (vehicles found timely, summed over the clips): {ceilings}."]
    return "\n".join(lines) + "\n"


def _sap_table(entry: dict, kind: str) -> str:
    """One condition's sAP50 (overall and per regime) and Q max of every fixed action and rule, forecast ``kind``."""

    def row(name: str, label: str, m: dict) -> list:
        return [name, label, fmt(_sap(m, kind)), *(fmt(_sap(m, kind, r)) for r in REGIMES), fmt(m["Q_max"], 1)]

    rows = [row(name, "fixed", m) for name, m in entry["fixed"].items()]
    for set_name, s in entry["sets"].items():
        rows += [
            row(f"{rule} ({set_name})", f"best fixed {s['best_fixed'][kind]}", m) for rule, m in s["rules"].items()
        ]
    return markdown_table(["policy", "kind", "sAP50", *(f"sAP50 {r}" for r in REGIMES), "Q max"], rows)


def _margin_table(entry: dict, forecasters) -> str:
    """Each rule minus its set's best fixed action (sAP50 points, overall and per regime), with its stopped-ego
    timely recall and precision and its share of the timely ceiling."""
    rows = []
    for set_name, s in entry["sets"].items():
        for rule, m in s["rules"].items():
            for kind in forecasters:
                best = entry["fixed"][s["best_fixed"][kind]]
                margin = [
                    None
                    if _sap(m, kind, r) is None or _sap(best, kind, r) is None
                    else round(_sap(m, kind, r) - _sap(best, kind, r), 4)
                    for r in ("overall", *REGIMES)
                ]
                stopped = m["forecast"][kind].get("stopped", {})
                rows.append(
                    [
                        set_name,
                        rule,
                        kind,
                        s["best_fixed"][kind],
                        *(fmt(v) for v in margin),
                        fmt(stopped.get("timely_recall")),
                        fmt(stopped.get("timely_precision")),
                        fmt(m["of_ceiling"]),
                    ]
                )
    header = ["set", "rule", "forecast", "best fixed", "overall", *REGIMES, "timely R stopped", "timely P stopped"]
    return markdown_table([*header, "timely found / ceiling"], rows)


def shares_figure(cfg: SwitchingConfig, data: dict):
    """Per condition, the share of processed frames each action gets from each set's rules, per regime."""
    bars = [(s, rule) for s in cfg.sets for rule in RULES]
    keys = [key for key, _, _ in conditions(cfg)]
    fig, axes = plt.subplots(len(keys), 1, figsize=(max(8, 1.9 * len(bars)), 3.6 * len(keys)), squeeze=False)
    names = [a.name for a in action_set("full")]
    colours = dict(zip(names, plt.cm.tab10.colors))
    for row, key in enumerate(keys):
        ax = axes[row][0]
        labels = []
        for x, (set_name, rule) in enumerate(bars):
            shares = data[key]["sets"][set_name]["rules"][rule]["shares"]
            for k, regime in enumerate(("overall", *REGIMES)):
                bottom = 0.0
                for name in names:
                    v = shares.get(regime, {}).get(name) or 0.0
                    ax.bar(
                        x + k * 0.2,
                        v,
                        0.18,
                        bottom=bottom,
                        color=colours[name],
                        label=name if x == 0 and k == 0 and row == 0 else None,
                    )
                    bottom += v
            labels.append(f"{rule}\n({set_name})")
        ax.set_xticks(np.arange(len(bars)) + 0.3, labels, fontsize=7)
        ax.set_ylabel("share of processed frames")
        ax.set_title(f"{key}: bars per rule = overall, " + ", ".join(REGIMES), fontsize=9)
    axes[0][0].legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.tight_layout()
    return fig
