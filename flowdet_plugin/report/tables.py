"""The tables of a report page, as plain data: a header and rows of cells (values, or links and verdicts).

Pages pass them to the templates, which only lay them out; every number comes from a file that the
command wrote (summary.json, compare.json, aggregate.json, the run records).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from flowdet_plugin.closedloop.criteria import record_outcome

REGIMES = ("overall", "stopped", "moving", "transition")


@dataclass(frozen=True)
class Cell:
    """A cell that is more than a value: a link (``href``, relative to the page) and/or a CSS class."""

    text: object
    href: str | None = None
    css: str | None = None


@dataclass(frozen=True, kw_only=True)
class Table:
    """``header`` and ``rows`` of equal length; ``name`` is the table's ``data-table`` in the page."""

    name: str
    header: tuple[str, ...]
    rows: list[list] = field(default_factory=list)
    caption: str | None = None


VERDICTS = {
    "passed": ("pass", "pass"),
    "failed": ("FAIL", "fail"),
    "skipped": ("skipped", "skipped"),
    "error": ("ERROR", "error"),
}


def verdict(outcome: str) -> Cell:
    """A pass / FAIL / skipped / ERROR cell for an outcome ('passed', 'failed', 'skipped' or 'error'); its
    class colours it and lets a test find it."""
    text, css = VERDICTS[outcome]
    return Cell(text, css=css)


def regimes_of(summary: dict) -> list[str]:
    """'overall' and the regimes a summary scored, in the order stopped, moving, transition."""
    return ["overall", *(g for g in REGIMES[1:] if g in summary.get("per_regime", {}))]


def _share(shares: dict | None) -> str:
    return " · ".join(f"{k} {v:.3f}" for k, v in (shares or {}).items()) or "–"


SCORE_HEADER = (
    "regime",
    "frames",
    "capture recall",
    "capture precision",
    "timely recall",
    "timely precision",
    "sAP50",
    "sAP50:95",
    "miss",
    "mean lag [frames]",
    "action share",
)


def score_table(summary: dict) -> Table:
    """Overall and per regime: capture and timely recall / precision, sAP (where the run scored it), shares."""
    rows = []
    streaming = summary.get("streaming", {})
    scored = regimes_of(summary)
    for regime in REGIMES:
        if regime not in scored:
            rows.append([regime, 0, *([Cell("no frames in this regime", css="muted")] + ["–"] * 8)])
            continue
        scores = summary["overall"] if regime == "overall" else summary["per_regime"][regime]
        stream = streaming.get(regime, {})
        shares = summary.get("action_share") if regime == "overall" else summary.get("action_share_per_regime", {})
        rows.append(
            [
                regime,
                scores["capture"]["frames"],
                scores["capture"]["recall"],
                scores["capture"]["precision"],
                scores["timely"]["recall"],
                scores["timely"]["precision"],
                stream.get("sAP50"),
                stream.get("sAP50_95"),
                stream.get("miss"),
                stream.get("mean_lag_frames"),
                _share(shares if regime == "overall" else shares.get(regime)),
            ]
        )
    caption = (
        "Capture: each result against the frame it was computed on. Timely: against the frame at which it "
        "is available. sAP: streaming AP, every frame answered by the newest result available at its time."
    )
    if not streaming:
        caption += " This run has no streaming scores (–)."
    return Table(name="scores", header=SCORE_HEADER, rows=rows, caption=caption)


def band_table(name: str, bands: dict) -> Table:
    """sAP per distance band or difficulty (``streaming.per_distance`` / ``per_difficulty``)."""
    rows = [[band, b["objects"], b["sAP50"], b["sAP50_95"]] for band, b in bands.items()]
    return Table(name=name, header=(name.replace("_", " "), "objects", "sAP50", "sAP50:95"), rows=rows)


def queue_table(summary: dict) -> Table:
    """A run's queue statistics and switching (time-average and maximum backlog, drops, skips, switches)."""
    q = summary["queue"]
    rows = [
        ["time-average backlog [frames]", q["time_average"]],
        ["max backlog [frames]", q["max"]],
        ["final backlog [frames]", q["final"]],
        ["frames that overflowed the buffer", q["dropped_frames"]],
        ["backlog dropped [frames of work]", q.get("dropped_work")],
        ["skipped frames", q.get("skipped_frames")],
        ["queue capacity [frames]", q["capacity"]],
        ["scheduler", q["scheduler"]],
        ["switches", summary["switches"]],
        ["decision cost [FLOPs]", summary.get("decision_flops")],
    ]
    return Table(name="queue", header=("queue", "value"), rows=rows)


def criteria_table(criteria: list[dict]) -> Table:
    """One closed-loop case's criteria: measured value, limit, result and why a criterion was skipped."""
    rows = [[c["name"], c["value"], c["limit"], verdict(record_outcome(c)), c.get("skipped") or ""] for c in criteria]
    return Table(name="criteria", header=("criterion", "measured", "limit", "result", "skipped because"), rows=rows)


def key_values(name: str, items: dict, header: tuple[str, str] = ("setting", "value")) -> Table:
    """Settings as given: floats as Python writes them (20.0, 0.5, 29.97002997002997), not to table digits."""
    return Table(name=name, header=header, rows=[[k, repr(v) if isinstance(v, float) else v] for k, v in items.items()])
