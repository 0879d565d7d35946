"""``flowdet sweep SPEC --backend local|ray --out DIR``: every run of the spec, resumable, then the aggregate.

Runs already done in DIR are skipped; each finished run is written at once (a crash or Ctrl-C loses
only the runs in flight). The aggregate (DIR/aggregate.json, .md, _timely_recall.png) covers every
run in DIR that this spec asks for.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from flowdet_plugin.common.plotting import plt
from flowdet_plugin.common.progress import progress
from flowdet_plugin.export.report import markdown_table, write_outputs
from flowdet_plugin.export.staging import output_lock, resumable_output_dir
from flowdet_plugin.sweep.aggregate import INTERVALS, V_shown, aggregate, format_interval
from flowdet_plugin.sweep.backends import check_reachable, run_local, run_ray
from flowdet_plugin.sweep.keys import keyed_tasks
from flowdet_plugin.sweep.spec import SweepSpec
from flowdet_plugin.sweep.store import RunStore

BACKENDS = ("local", "ray")
AGGREGATE_FILES = ("aggregate.json", "aggregate.md", "aggregate_timely_recall.png")


def check_backend(backend: str, workers: int, address: str | None) -> None:
    """A ``ValueError`` or ``RuntimeError`` for a backend, worker count or Ray address that cannot run
    anything (a Ray address where nothing answers included), before anything is created."""
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
    if workers < 1:
        raise ValueError(f"workers: expected >= 1, got {workers}")
    if address is not None and backend != "ray":
        raise ValueError(f"--address {address}: a Ray cluster's address, read only with --backend ray")
    if backend == "ray" and address not in (None, "auto"):
        check_reachable(address)


def run_sweep(
    spec: SweepSpec, out: Path, backend: str = "local", *, workers: int = 2, address: str | None = None, **kwargs
) -> dict:
    """``_sweep_into`` while holding ``out``'s lock: another flowdet process writing there is refused, and
    none can replace the folder while its runs are written. The backend is checked first, so a refused
    one creates nothing."""
    check_backend(backend, workers, address)
    with output_lock(Path(out)):
        return _sweep_into(spec, out, backend, workers, address, **kwargs)


def run_tasks(
    tasks: list[dict],
    out: Path,
    *,
    backend: str,
    workers: int,
    address: str | None,
    command: str,
    label: str,
    kept: tuple[str, ...] = (),
) -> tuple[list[tuple[str, dict]], dict, list[dict | None]]:
    """Execute the ``tasks`` not yet done into ``out`` (a folder of flowdet ``command``'s own; the caller
    holds its lock); returns the keyed tasks, the counts and every task's record (None: none yet).

    The files a finished run writes from the records (``kept``: suite.json, junit.xml, the report...) stay
    as they were until the caller rewrites them. An interrupt (Ctrl-C, SIGTERM) stops the runs at once
    (``sweep/backends.py``), says on stderr what was kept, and is raised again.
    """
    store = RunStore(resumable_output_dir(out, command))
    keyed = keyed_tasks(tasks)
    todo = [(key, p, str(store.artefacts(key))) for key, p in keyed if not store.done(key)]
    counts = {"runs": len(keyed), "skipped": len(keyed) - len(todo), "ok": 0, "error": 0}
    bar = progress(total=len(todo), desc=f"{label} ({backend}, {workers} workers)", unit="run")

    def on_record(key: str, record: dict) -> None:
        store.write(key, record)
        counts[record["status"]] += 1
        bar.update(1)

    start = time.perf_counter()
    try:
        if todo:
            calibrate_detectors([p for _, p, _ in todo])
            if backend == "local":
                run_local(todo, workers, on_record)
            else:
                run_ray(todo, workers, on_record, address=address)
    except KeyboardInterrupt:
        bar.close()
        _say_stopped(out, counts, len(todo), kept)
        raise
    finally:
        bar.close()
    counts["wall_s"] = round(time.perf_counter() - start, 2)
    return keyed, counts, [store.record(key) for key, _ in keyed]


def calibrate_detectors(tasks: list[dict]) -> None:
    """Time each user's detector the tasks run (``params["locations"]["detector"]``) against ours here, once, before
    any worker starts (``runs/user_detector.py``; not one run at our latencies, ``detector_cost`` ``ours``): the
    workers of this machine then read the cached ratios instead of each timing it while the others load the cores."""
    used = {
        (p["locations"]["detector"], p["actions"])
        for p in tasks
        if p.get("detector") is not None and p.get("detector_cost", "measured") == "measured"
    }
    if not used:
        return
    from flowdet_plugin.detectors.user import parse_detector_ref
    from flowdet_plugin.runs.user_detector import calibrated_ratios
    from flowdet_plugin.selection.action_sets import action_set

    for location, actions in sorted(used):
        calibrated_ratios(parse_detector_ref(location), action_set(actions))


def _say_stopped(out: Path, counts: dict, todo: int, kept: tuple[str, ...]) -> None:
    """What an interrupted run kept, on stderr."""
    done = counts["ok"] + counts["error"]
    earlier = [name for name in kept if (Path(out) / name).exists()]
    left = f"the earlier {', '.join(earlier)} left as they were" if earlier else f"no {', '.join(kept)} written"
    print(
        f"flowdet: stopped: {done} of {todo} runs finished this time and are kept in {out}/runs/ "
        f"({counts['skipped']} were done before), {todo - done} not run; {left}; "
        "the same command resumes",
        file=sys.stderr,
    )


def _sweep_into(
    spec: SweepSpec,
    out: Path,
    backend: str,
    workers: int,
    address: str | None,
    command: str = "sweep",
    kept: tuple[str, ...] = (),
) -> dict:
    """Every run of ``spec`` into ``out`` (``run_tasks``), then the aggregate. Returns the counts, the
    run keys and the aggregate rows."""
    keyed, counts, records = run_tasks(
        spec.tasks(),
        out,
        backend=backend,
        workers=workers,
        address=address,
        command=command,
        label=f"sweep {spec.name}",
        kept=(*AGGREGATE_FILES, *kept),
    )
    rows = aggregate([r for r in records if r is not None])
    errors = {
        key: f"{p['scenario']} {p['policy']} seed {p['seed']}: " + " ".join(r["error"].split())[:300]
        for (key, p), r in zip(keyed, records)
        if r is not None and r["status"] == "error"
    }
    data = {
        "spec": spec.model_dump(),
        "counts": counts,
        "errors": errors,
        "keys": [key for key, _ in keyed],
        "rows": rows,
    }
    write_outputs(
        Path(out),
        "aggregate",
        data,
        markdown=_markdown(spec, counts, errors, rows),
        figures={"timely_recall": _figure(rows)},
    )
    return data


def _markdown(spec: SweepSpec, counts: dict, errors: dict, rows: list[dict]) -> str:
    columns = [
        "capture_recall[overall]",
        "timely_recall[overall]",
        "timely_precision[overall]",
        "queue_mean",
        "queue_max",
        "hybrid_share",
    ]
    if spec.kind == "closed_loop":
        columns += ["passed", "collision", "min_ttc_s"]
    table = [
        [
            r["scenario"],
            r["policy"],
            V_shown(r["policy"], r["V"]),
            "camera" if r["platform_scale"] is None else r["platform_scale"],
            len(r["seeds"]),
            *(format_interval(r["metrics"].get(c, {})) for c in columns),
        ]
        for r in rows
    ]
    regimes = sorted(
        {k.split("[")[1][:-1] for r in rows for k in r["metrics"] if k.startswith("timely_recall[")} - {"overall"}
    )
    per_regime = [
        [
            r["scenario"],
            r["policy"],
            V_shown(r["policy"], r["V"]),
            *(format_interval(r["metrics"].get(f"timely_recall[{g}]", {})) for g in regimes),
        ]
        for r in rows
    ]
    lines = [
        f"# Sweep {spec.name}",
        "",
        f"{counts['runs']} runs: {counts['skipped']} already done, {counts['ok']} ok, {counts['error']} failed this "
        "time "
        f"({counts['wall_s']} s). {INTERVALS}",
        "",
        markdown_table(["scenario", "policy", "V", "platform scale", "seeds", *columns], table),
        "",
        "## Timely recall per regime",
        "",
        markdown_table(["scenario", "policy", "V", *regimes], per_regime),
    ]
    if errors:
        lines += ["", "## Failed runs", ""] + [f"- `{k}`: {v}" for k, v in errors.items()]
    return "\n".join(lines)


def _bar_label(row: dict) -> str:
    """A bar's legend: scenario, policy and, where it applies, V."""
    v = V_shown(row["policy"], row["V"])
    return f"{row['scenario']} {row['policy']}" + ("" if v == "–" else f" V={v}")


def _figure(rows: list[dict]):
    fig, ax = plt.subplots(figsize=(9, 4))
    regimes = ["overall", "stopped", "moving", "transition"]
    width = 0.8 / max(1, len(rows))
    for i, r in enumerate(rows):
        metrics = [r["metrics"].get(f"timely_recall[{g}]", {}) for g in regimes]
        means = [float("nan") if m.get("mean") is None else m["mean"] for m in metrics]  # nan: no bar, not 0
        below = [means[j] - m["low"] if m.get("low") is not None else 0.0 for j, m in enumerate(metrics)]
        above = [m["high"] - means[j] if m.get("high") is not None else 0.0 for j, m in enumerate(metrics)]
        xs = [j + i * width for j in range(len(regimes))]
        ax.bar(
            xs,
            means,
            width,
            yerr=[below, above],
            capsize=3,
            label=_bar_label(r),
        )
    empty = {g for g in regimes if all(r["metrics"].get(f"timely_recall[{g}]", {}).get("mean") is None for r in rows)}
    labels = [f"{g}\n(no frames)" if g in empty else g for g in regimes]
    ax.set_xticks([j + 0.4 - width / 2 for j in range(len(regimes))], labels)
    ax.set_ylabel("timely recall (mean, 95% CI)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, axis="y")
    return fig
