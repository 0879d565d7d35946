"""One report page per kind of result folder, built from the folder's files alone.

Each ``*_page(folder)`` reads what its command wrote and returns the template and its context; a
missing or unreadable file is a ``ReportError`` that names it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from markdown_it import MarkdownIt
from markupsafe import Markup

from flowdet_plugin.closedloop.criteria import outcome, record_outcome
from flowdet_plugin.export.policy_table import POLICY_HEADER, policy_notes, policy_rows
from flowdet_plugin.report.headlines import compare_headline, run_headline
from flowdet_plugin.report.render import image_uri
from flowdet_plugin.report.tables import (
    Cell,
    Table,
    band_table,
    criteria_table,
    key_values,
    queue_table,
    regimes_of,
    score_table,
    verdict,
)
from flowdet_plugin.selection.operating_point import OperatingPoint, describe
from flowdet_plugin.sweep.aggregate import INTERVALS, V_shown, format_interval

REPORT = "report.html"


class ReportError(ValueError):
    """A folder's files cannot be made into a report; the message names the file."""


@dataclass(frozen=True)
class Figure:
    """A figure of a result folder on its page: its title, its file and the image embedded as a data URI."""

    title: str
    file: str
    uri: str


@dataclass(frozen=True, kw_only=True)
class Video:
    """The annotated video: ``src`` relative to the page, ``fps`` its frame rate, ``timeline`` one entry a frame."""

    src: str
    fps: float
    timeline: list[dict]
    ground_truth: bool = True


def require(record, where: str | Path, *keys: str) -> dict:
    """``record`` when it is a JSON object holding ``keys``; else a ``ReportError`` naming ``where``."""
    if not isinstance(record, dict):
        raise ReportError(f"{where}: expected a JSON object, got {type(record).__name__}")
    missing = [k for k in keys if k not in record]
    if missing:
        raise ReportError(f"{where}: no {', '.join(missing)}; the report needs it")
    return record


def read_json(path: Path, *keys: str) -> dict:
    """The JSON object in ``path``, holding ``keys``; a ``ReportError`` naming the file otherwise."""
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise ReportError(f"{path}: missing; the report needs it (was the command interrupted?)") from None
    except (OSError, ValueError) as exc:
        raise ReportError(f"{path}: cannot be read as JSON ({exc})") from None
    return require(data, path, *keys)


def read_jsonl(path: Path) -> list[dict]:
    """The records of a JSON-lines file, at least one; a ``ReportError`` naming the file otherwise."""
    try:
        records = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    except FileNotFoundError:
        raise ReportError(f"{path}: missing; the report needs it") from None
    except (OSError, ValueError) as exc:
        raise ReportError(f"{path}: cannot be read as JSON lines ({exc})") from None
    if not records:
        raise ReportError(f"{path}: empty; the report needs its records")
    return records


def figures(folder: Path, titles: dict[str, str]) -> list[Figure]:
    """The PNGs of ``titles`` (file name -> title), embedded; a ``ReportError`` naming one that is missing."""
    for name in titles:
        if not (folder / name).is_file():
            raise ReportError(f"{folder / name}: missing; the report needs it")
    return [Figure(title, name, image_uri(folder / name)) for name, title in titles.items()]


RUN_PARAMS = ("scenario", "policy", "seed", "V")  # what the sweep page shows of each run's parameters


def files_of(folder: Path) -> list[dict]:
    """The folder's own files (not hidden, not the report), for the page's file list."""
    return [
        {"name": p.name + ("/" if p.is_dir() else ""), "bytes": None if p.is_dir() else p.stat().st_size}
        for p in sorted(folder.iterdir())
        if not p.name.startswith(".") and p.name != REPORT
    ]


SOURCES = {"clip": "clip folder", "video_file": "video file", "images": "image folder"}


def settings_table(
    config: dict, scenario: dict, not_shown: tuple[str, ...] = (), *, in_force: dict | None = None
) -> Table:
    """The scenario the run used (name, seed, camera) and its configuration; where the frames came from.
    A field the config left to its default shows the value in force (``in_force``), marked "(default)"."""
    in_force = in_force or {}
    source = next(((label, config[k]) for k, label in SOURCES.items() if config.get(k) is not None), None)
    shown = {
        "scenario": scenario.get("name", config.get("scenario")),
        **(
            {f"frames from ({source[0]})": source[1]}
            if source
            else {"scenario file / name given": config.get("scenario")}
        ),
        "seed": scenario.get("seed", config.get("seed")),
        "camera [px]": scenario.get("camera"),
        "camera rate [frames/s]": scenario.get("fps", config.get("fps")),
    }
    hidden = ("scenario", "seed", "acc", *SOURCES, *not_shown)
    ordered = sorted(config.items(), key=lambda kv: kv[0] != "policy")  # what ran first, then the config's order
    shown.update(
        {
            k: f"{in_force[k]} (default)" if v is None and in_force.get(k) is not None else v
            for k, v in ordered
            if k not in hidden
        }
    )
    return key_values("settings", shown)


def _operating_point(record: dict | None) -> str | None:
    """The terminal's line for the operating point (``describe``), with its warning."""
    if not record:
        return None
    point = OperatingPoint(**record)
    return describe(point) + (f". Warning: {point.warning}" if point.warning else "")


def _actions(summary: dict) -> Table | None:
    actions = summary.get("actions")
    if not actions:
        return None
    header = ("action", "detector", "input size", "flow estimator", "service [frames]", "expected precision")
    rows = [
        [a["name"], a["detector"], a["input_size"], a["ofen"], a["service"], a.get("expected_precision")]
        for a in actions
    ]
    return Table(name="actions", header=header, rows=rows)


def _speed(summary: dict) -> Table | None:
    stages = summary.get("wall_ms_per_frame")
    if not stages:
        return None
    rows = [[stage, ms] for stage, ms in stages.items()]
    rows.append(["frame loop [frames/s]", summary.get("frames_per_second")])
    caption = "Wall clock on the machine that ran it (the two processes overlap); not part of any score."
    return Table(name="speed", header=("stage", "wall ms per frame"), rows=rows, caption=caption)


def _timeline(records: list[dict]) -> list[dict]:
    return [
        {
            "frame": r["frame"],
            "t": r["t"],
            "regime": r["regime"],
            "action": r["decision"]["action"],  # SKIPPED for a frame the scheduler skipped
            "backlog": r["decision"]["backlog_after"],
            "detections": len(r["detections"]),
        }
        for r in records
    ]


def run_page(folder: Path) -> tuple[str, dict]:
    """``flowdet run`` (and each run of a sweep): settings, scores per regime, queue, plots, video."""
    summary = read_json(folder / "summary.json", "config")
    config, scenario = summary["config"], summary.get("scenario", {})
    records = read_jsonl(folder / "frames.jsonl")
    streaming = summary.get("streaming", {})
    video = None
    if (folder / "annotated.mp4").is_file():
        video = Video(
            src="annotated.mp4",
            fps=summary["scenario_fps"],
            timeline=_timeline(records),
            ground_truth="overall" in summary,
        )
    name = scenario.get("name", config["scenario"])
    return "run.html.j2", {
        "title": f"run · {name} · {config['policy']}",
        "headline": run_headline(summary, config["policy"]),
        "scenario": name,
        "settings": settings_table(config, scenario, in_force=summary.get("in_force")),
        "operating_point": _operating_point(summary.get("operating_point")),
        "actions": _actions(summary),
        "scores": score_table(summary) if "overall" in summary else None,
        "not_scored": summary.get("not_scored_because"),
        "bands": [band_table(k, streaming[k]) for k in ("per_distance", "per_difficulty") if k in streaming],
        "queue": queue_table(summary),
        "speed": _speed(summary),
        "figures": figures(
            folder,
            {
                "queue.png": "Queue backlog and decisions over time",
                "latency_cdf.png": "Latency CDF per action",
            },
        ),
        "video": video,
    }


def case_page(folder: Path) -> tuple[str, dict]:
    """One closed-loop scenario test: its criteria (measured against limits), scores, queue and plot."""
    summary = read_json(folder / "summary.json")
    config = summary["config"]
    return "case.html.j2", {
        "title": f"scenario test · {config['scenario']} · {config['policy']} seed {config['seed']}",
        "scenario": config["scenario"],
        "outcome": outcome(summary["criteria"]),
        "criteria": criteria_table(summary["criteria"]),
        "settings": settings_table(config, summary.get("scenario", {}), in_force=summary.get("in_force")),
        "measured": key_values("measured", {k: v for k, v in summary["measured"].items() if k != "timely_recall"}),
        "scores": score_table(summary),
        "queue": queue_table(summary),
        "figures": figures(folder, {"closed_loop.png": "Closed loop: gap, speeds, commands and the queue"}),
    }


def compare_page(folder: Path) -> tuple[str, dict]:
    """``flowdet compare``: every policy on the same frames, the offline optimum and the timely ceiling."""
    data = read_json(folder / "compare.json")
    scenario = data.get("scenario", {})
    policies = data["policies"]
    first = next(iter(policies.values()))
    regimes = [g for g in regimes_of(first) if g != "overall"]
    per_regime = []
    for policy, s in policies.items():
        row = [policy]
        for g in regimes:
            row += [s["per_regime"].get(g, {}).get("timely", {}).get("recall"), s["streaming"].get(g, {}).get("sAP50")]
        per_regime.append(row)
    regime_header = ("policy", *(f"{g} {m}" for g in regimes for m in ("timely recall", "sAP50")))
    return "compare.html.j2", {
        "title": f"compare · {scenario.get('name', data['config']['scenario'])}",
        "headline": compare_headline(policies, first.get("frames")),
        "scenario": scenario.get("name", data["config"]["scenario"]),
        "settings": settings_table(data["config"], scenario, ("policy", "video"), in_force=data.get("in_force")),
        "operating_point": _operating_point(data.get("operating_point")),
        "policies": Table(name="policies", header=POLICY_HEADER, rows=policy_rows(policies)),
        "per_regime": Table(name="per_regime", header=regime_header, rows=per_regime),
        "notes": policy_notes(policies, data["scheduler"]),
        "figures": figures(folder, {"compare_fig4.png": "Fig. 4: queue backlog and time-average recall"}),
    }


def run_link(folder: Path, key: str) -> str | None:
    """The relative link to run ``key``'s own page in a sweep's folder (None when it has none)."""
    return f"runs/{key}/{REPORT}" if (folder / "runs" / key / REPORT).is_file() else None


def tests_page(folder: Path) -> tuple[str, dict]:
    """``flowdet test-scenarios``: one table per scenario, a row per case, each criterion's value and limit."""
    from flowdet_plugin.closedloop.cases import case_outcome, scenario_cases

    data = read_json(folder / "aggregate.json")
    cases = scenario_cases(folder, data["keys"])
    suites = []
    for scenario in dict.fromkeys(c["scenario"] for c in cases):
        mine = [c for c in cases if c["scenario"] == scenario]
        criteria = list(dict.fromkeys(r["name"] for c in mine for r in c["results"]))
        rows = []
        for c in mine:
            results = {r["name"]: r for r in c["results"]}
            reasons = {r.get("skipped") for r in c["results"]}
            shared = reasons.pop() if len(reasons) == 1 and c["results"] else None  # every criterion, one reason
            cells = [_criterion_cell(results[n], said=shared) if n in results else "–" for n in criteria]
            status = verdict(case_outcome(c))
            if shared:
                status = Cell(f"{status.text}: {shared}", css=status.css)
            rows.append([Cell(c["name"], href=run_link(folder, c["key"])), status, c["time_s"], *cells])
        suites.append(Table(name=scenario, header=("case", "result", "time [s]", *criteria), rows=rows))
    outcomes = [case_outcome(c) for c in cases]
    errors = [{"name": f"{c['scenario']} {c['name']}", "text": c["error"]} for c in cases if c["error"]]
    return "tests.html.j2", {
        "title": f"scenario tests · {outcomes.count('passed')}/{len(cases)} passed",
        "scenario": ", ".join(dict.fromkeys(c["scenario"] for c in cases)),
        "passed": outcomes.count("passed"),
        "skipped": outcomes.count("skipped"),
        "total": len(cases),
        "suites": suites,
        "errors": errors,
        "aggregate": _aggregate_table(data["rows"]),
        "figures": figures(folder, {"aggregate_timely_recall.png": "Timely recall per regime (mean, 95% CI)"}),
    }


def _value(value) -> str:
    return "–" if value is None else (f"{value:.4g}" if isinstance(value, float) else str(value))


def _criterion_cell(result: dict, said: str | None = None) -> Cell:
    """'value (limit L)' coloured by its outcome; 'skipped: why (limit L)' for a criterion not measured
    ('skipped (limit L)' when the case's result cell already says why: ``said``)."""
    why = result.get("skipped")
    shown = ("skipped" if why == said else f"skipped: {why}") if why else _value(result["value"])
    return Cell(f"{shown} (limit {_value(result['limit'])})", css=verdict(record_outcome(result)).css)


AGGREGATE_COLUMNS = (
    "capture_recall[overall]",
    "timely_recall[overall]",
    "timely_precision[overall]",
    "sAP50[overall]",
    "queue_mean",
    "queue_max",
    "hybrid_share",
    "passed",
    "min_ttc_s",
)


def _interval(metric: dict | None, seeds: int) -> str:
    """'mean [95% interval]' of an aggregate metric, with its n where a run had none of it."""
    if not metric or metric["mean"] is None:
        return "–"
    return format_interval(metric) + ("" if metric["n"] == seeds else f" (n={metric['n']})")


def _metric_title(name: str) -> str:
    """'timely_recall[overall]' -> 'timely recall'; other regimes stay in brackets."""
    return name.replace("[overall]", "").replace("_", " ")


def _aggregate_table(rows: list[dict]) -> Table:
    columns = [c for c in AGGREGATE_COLUMNS if any(c in r["metrics"] for r in rows)]
    body = [
        [
            r["scenario"],
            r["policy"],
            V_shown(r["policy"], r["V"]),
            "camera" if r["platform_scale"] is None else r["platform_scale"],
            ", ".join(str(s) for s in r["seeds"]),
            *(_interval(r["metrics"].get(c), len(r["seeds"])) for c in columns),
        ]
        for r in rows
    ]
    caption = INTERVALS
    header = ("scenario", "policy", "V", "platform scale", "seeds", *map(_metric_title, columns))
    return Table(name="aggregate", header=header, rows=body, caption=caption)


def sweep_page(folder: Path) -> tuple[str, dict]:
    """``flowdet sweep``: the aggregate with its intervals, and every run linked."""
    from flowdet_plugin.sweep.store import RunStore

    data = read_json(folder / "aggregate.json")
    store = RunStore(folder)
    runs, errors = [], []
    for key in data["keys"]:
        rec = store.record(key)
        if rec is None:
            runs.append([key, "–", "–", "–", "–", Cell("not run", css="error"), None, None, None])
            continue
        where = store.runs / f"{key}.json"
        p = require(require(rec, where, "params", "status")["params"], f"{where} params", *RUN_PARAMS)
        ok = rec["status"] == "ok"
        result = rec["result"] if ok else {}
        if not ok:
            name = f"{key}: {p['scenario']} {p['policy']} seed {p['seed']}"
            errors.append({"name": name, "text": rec.get("error", "") + "\n" + rec.get("traceback", "")})
        runs.append(
            [
                Cell(key, href=run_link(folder, key)),
                p["scenario"],
                p["policy"],
                p["seed"],
                V_shown(p["policy"], p["V"]),
                Cell("ok", css="pass") if ok else Cell("error", css="error"),
                result.get("overall", {}).get("timely", {}).get("recall"),
                result.get("streaming", {}).get("overall", {}).get("sAP50"),
                result.get("queue", {}).get("time_average"),
            ]
        )
    header = ("run", "scenario", "policy", "seed", "V", "status", "timely recall", "sAP50", "Q time-average")
    spec = data["spec"]
    return "sweep.html.j2", {
        "title": f"sweep · {spec['name']}",
        "scenario": ", ".join(spec["scenarios"]),
        "counts": data["counts"],
        "spec": key_values("spec", {k: v for k, v in spec.items() if v is not None}, ("field", "value")),
        "aggregate": _aggregate_table(data["rows"]),
        "runs": Table(name="runs", header=header, rows=runs),
        "errors": errors,
        "figures": figures(folder, {"aggregate_timely_recall.png": "Timely recall per regime (mean, 95% CI)"}),
    }


def _markdown() -> MarkdownIt:
    """CommonMark with tables; raw HTML in the text is shown as text, never run, and no image is fetched
    (the page stays offline)."""
    return MarkdownIt("commonmark", {"html": False}).enable("table").disable("image")


def experiment_page(folder: Path) -> tuple[str, dict]:
    """``flowdet experiment``: each experiment's table (its NAME.md) and figures (NAME_*.png)."""
    md = _markdown()
    sections = []
    for table in sorted(folder.glob("*.md")):
        name = table.stem
        if not (folder / f"{name}.json").is_file():
            continue
        pngs = sorted(p.name for p in folder.glob(f"{name}_*.png"))
        sections.append(
            {
                "name": name,
                "html": Markup(md.render(table.read_text())),
                "figures": figures(folder, {p: p.removeprefix(f"{name}_").removesuffix(".png") for p in pngs}),
            }
        )
    if not sections:
        raise ReportError(f"{folder}: no experiment results (NAME.json with NAME.md) to report")
    return "experiment.html.j2", {
        "title": "experiment · " + ", ".join(s["name"] for s in sections),
        "scenario": None,
        "sections": sections,
    }
