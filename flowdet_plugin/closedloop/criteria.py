"""Pass/fail criteria of a closed-loop run (scenario_runner style), evaluated on its trace.

``measure(trace, summary)`` reduces a run to the measured quantities; ``evaluate(criteria, ...)``
compares them with a scenario's ``CriteriaSpec`` and returns one ``CriterionResult`` per criterion
that is set. From pytest: ``assert all(r.passed for r in results), failures(results)``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from scenarios.spec import CriteriaSpec


@dataclass(frozen=True)
class CriterionResult:
    name: str
    value: float | bool | None
    limit: float | bool
    passed: bool

    def message(self) -> str:
        return f"{self.name}: {self.value} (limit {self.limit}) {'passed' if self.passed else 'FAILED'}"

    def to_record(self) -> dict:
        return asdict(self)


def measure(trace: list[dict], summary: dict) -> dict:
    """The quantities the criteria check: collision, min TTC / headway / gap (None if never
    defined), queue, timely recall per regime."""
    truths = [r["closed_loop"]["truth"] for r in trace]

    def lowest(key: str) -> float | None:  # None: never defined in the run (no leader closing in)
        return min((t[key] for t in truths if t[key] is not None), default=None)

    recall = {
        "overall": summary["overall"]["timely"]["recall"],
        **{k: v["timely"]["recall"] for k, v in summary["per_regime"].items()},
    }
    return {
        "collision": bool(summary["collision"]),
        "min_ttc_s": lowest("ttc_s"),
        "min_headway_s": lowest("headway_s"),
        "min_gap_m": lowest("gap_m"),
        "queue_mean": summary["queue"]["time_average"],
        "queue_max": summary["queue"]["max"],
        "timely_recall": recall,
    }


def evaluate(criteria: CriteriaSpec, measured: dict) -> list[CriterionResult]:
    """One result per criterion that ``criteria`` sets."""
    results = []
    if criteria.no_collision:
        results.append(CriterionResult("no_collision", not measured["collision"], True, not measured["collision"]))
    for name, key in (("min_ttc_s", "min_ttc_s"), ("min_headway_s", "min_headway_s"), ("min_gap_m", "min_gap_m")):
        limit = getattr(criteria, name)
        if limit is not None:
            value = measured[key]
            results.append(CriterionResult(name, value, limit, value is None or value >= limit))
    for name, key in (("max_queue_mean", "queue_mean"), ("max_queue_max", "queue_max")):
        limit = getattr(criteria, name)
        if limit is not None:
            results.append(CriterionResult(name, measured[key], limit, measured[key] <= limit))
    for regime, limit in criteria.min_recall.items():
        value = measured["timely_recall"].get(regime)
        results.append(CriterionResult(f"min_recall[{regime}]", value, limit, value is not None and value >= limit))
    return results


def failures(results: list[CriterionResult]) -> str:
    """The failed criteria, one per line (empty when all passed)."""
    return "\n".join(r.message() for r in results if not r.passed)
