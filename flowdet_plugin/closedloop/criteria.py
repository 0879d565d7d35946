"""Pass/fail criteria of a closed-loop run (scenario_runner style), evaluated on its trace.

``measure(trace, summary)`` reduces a run to the measured quantities; ``evaluate(criteria, ...)``
compares them with a scenario's ``CriteriaSpec`` and returns one ``CriterionResult`` per criterion
that is set. From pytest: ``assert all(r.passed for r in results), failures(results)``.

A criterion that the run did not measure is *skipped*, with the reason, and has not passed: a
quantity never defined (no leader closed in: no TTC), or a run that ended before the scenario's
last scripted event. Such a short run still fails a worst-case limit it already broke (a
collision, a TTC, headway or gap below its limit, a maximum queue above its limit: more time cannot
undo them); every other verdict of it (a time-average, a recall) is skipped.
"""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass

from scenarios.spec import CriteriaSpec, ScenarioSpec

LEADER_LIMITS = {  # criterion -> why it is unmeasured when its quantity was never defined
    "min_ttc_s": "no leader closed in",
    "min_headway_s": "the ego never followed a leader faster than 1 m/s",
    "min_gap_m": "no leader in the ego's lane",
}
QUEUE_LIMITS = {"max_queue_mean": "queue_mean", "max_queue_max": "queue_max"}


@dataclass(frozen=True, kw_only=True)
class CriterionResult:
    """One criterion's verdict: the measured value, its limit, whether it passed, and why it was skipped if so."""

    name: str
    value: float | bool | None
    limit: float | bool
    passed: bool
    skipped: str | None = None  # why the criterion was not measured (then passed is False)

    @property
    def outcome(self) -> str:
        """'passed', 'failed' or 'skipped'."""
        return "skipped" if self.skipped else "passed" if self.passed else "failed"

    def message(self) -> str:
        """One line: name, value, limit and verdict."""
        verdict = f"skipped: {self.skipped}" if self.skipped else "passed" if self.passed else "FAILED"
        return f"{self.name}: {self.value} (limit {self.limit}) {verdict}"

    def to_record(self) -> dict:
        """The result as a plain dict of its fields."""
        return asdict(self)


def last_event_s(spec: ScenarioSpec) -> float:
    """The time [s] of the scenario's last scripted change (a target speed of the ego or the lead, or
    the traffic's speed scale) within its duration; 0 when nothing changes."""
    changes = [0.0, *_changes(spec.ego.profile, "speed", loop=spec.ego.loop, until=spec.duration)]
    if spec.lead is not None:
        changes += _changes(spec.lead.profile, "speed", loop=spec.lead.loop, until=spec.duration)
    if spec.traffic.speed_profile:
        changes += _changes(spec.traffic.speed_profile, "scale", loop=True, until=spec.duration)
    return max(changes)


def _changes(segments, attr: str, *, loop: bool, until: float) -> list[float]:
    """Times in (0, until) [s] at which a piecewise profile's ``attr`` takes a new value."""
    times, t, value = [], 0.0, None
    for seg in itertools.cycle(segments) if loop else segments:
        if t >= until:
            break
        new = getattr(seg, attr)
        if value is not None and new != value:
            times.append(round(t, 6))
        value, t = new, t + seg.duration
    return times


def ends_early(end_s: float, event_s: float) -> str | None:
    """Why a run that ended at ``end_s`` [s] cannot pass criteria: it stopped before the scenario's
    last scripted event at ``event_s`` [s]; None when it saw that event."""
    if end_s >= event_s:
        return None
    return f"the run ended at {end_s:.1f} s, before the scenario's last scripted event at {event_s:g} s"


def planned_end_s(spec: ScenarioSpec, *, frames: int | None, fps: float | None) -> float:
    """Capture time [s] of the last frame of a closed-loop run of ``frames`` (default: the
    scenario's duration) at ``fps`` (default: the scenario's), when nothing ends it sooner."""
    if fps is not None:
        spec = spec.with_overrides(camera={"fps": fps})
    count = spec.frame_count if frames is None else frames
    return (count - 1) / spec.camera.fps


def short_run_warning(spec: ScenarioSpec, *, frames: int | None, fps: float | None) -> str | None:
    """A warning when a run of ``frames`` at ``fps`` would end before the scenario's last scripted event."""
    why = ends_early(planned_end_s(spec, frames=frames, fps=fps), last_event_s(spec))
    return None if why is None else f"{spec.name}: {why}; the criteria it cannot show are skipped, not passed"


def measure(trace: list[dict], summary: dict) -> dict:
    """The quantities the criteria check: collision, min TTC / headway / gap (None if never
    defined), queue, timely recall per regime, and when the run ended (``end_s``, the last frame's
    capture time [s]) against the scenario's ``last_event_s`` [s]."""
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
        "end_s": trace[-1]["t"],
        "last_event_s": summary["last_event_s"],
    }


def evaluate(criteria: CriteriaSpec, measured: dict) -> list[CriterionResult]:
    """One result per criterion that ``criteria`` sets; unmeasured ones skipped, with the reason."""
    short = ends_early(measured["end_s"], measured["last_event_s"])
    results = []
    if criteria.no_collision:
        safe = not measured["collision"]
        results.append(_judge("no_collision", safe, True, ok=safe, short=short, worst_case=True))
    for name, absent in LEADER_LIMITS.items():
        limit, value = getattr(criteria, name), measured[name]
        if limit is not None:
            ok = value is not None and value >= limit
            results.append(_judge(name, value, limit, ok=ok, absent=absent, short=short, worst_case=True))
    for name, key in QUEUE_LIMITS.items():
        limit, value = getattr(criteria, name), measured[key]
        if limit is not None:
            # a maximum above its limit stays there; a time-average can still fall in the frames not run
            worst = name == "max_queue_max"
            results.append(_judge(name, value, limit, ok=value <= limit, short=short, worst_case=worst))
    for regime, limit in criteria.min_recall.items():
        value = measured["timely_recall"].get(regime)
        ok = value is not None and value >= limit
        absent = f"no vehicle to find in {regime} frames"
        results.append(
            _judge(f"min_recall[{regime}]", value, limit, ok=ok, absent=absent, short=short, worst_case=False)
        )
    return results


def _judge(
    name: str,
    value: float | bool | None,
    limit: float | bool,
    *,
    ok: bool,
    absent: str = "not measured",
    short: str | None,
    worst_case: bool,
) -> CriterionResult:
    """The verdict on one criterion: skipped when its ``value`` was never defined (``absent``) or the
    run ended early (``short``), unless it is a ``worst_case`` limit the run already broke."""
    if value is None:
        return CriterionResult(name=name, value=value, limit=limit, passed=False, skipped=absent)
    if short is not None and (ok or not worst_case):
        return CriterionResult(name=name, value=value, limit=limit, passed=False, skipped=short)
    return CriterionResult(name=name, value=value, limit=limit, passed=ok)


def record_outcome(record: dict) -> str:
    """'skipped' (not measured), 'passed' or 'failed': one criterion record's outcome."""
    return "skipped" if record.get("skipped") else "passed" if record["passed"] else "failed"


def outcome(records: list[dict]) -> str:
    """'failed' when a criterion record failed, else 'skipped' when one was not measured, else 'passed'."""
    outcomes = {record_outcome(r) for r in records}
    return "failed" if "failed" in outcomes else "skipped" if "skipped" in outcomes else "passed"


def skip_reasons(records: list[dict]) -> str:
    """Why criterion records were skipped, each reason once with the criteria it covers:
    'no leader closed in (min_ttc_s); the run ended ... (no_collision, min_gap_m)'."""
    names: dict[str, list[str]] = {}
    for r in records:
        if r.get("skipped"):
            names.setdefault(r["skipped"], []).append(r["name"])
    return "; ".join(f"{why} ({', '.join(covered)})" for why, covered in names.items())


def failures(results: list[CriterionResult]) -> str:
    """The criteria that did not pass (failed or skipped), one per line (empty when all passed)."""
    return "\n".join(r.message() for r in results if not r.passed)
