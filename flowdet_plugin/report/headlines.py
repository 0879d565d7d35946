"""One line at the top of a report page that says what happened, before any table."""

from __future__ import annotations

from flowdet_plugin.report.tables import REGIMES


def _number(value, digits: int = 3) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def run_headline(summary: dict, policy: str) -> str:
    """ "570 frames, lyapunov: sAP50 0.283; timely recall stopped 0.45, moving 0.44, transition 0.41 (no
    stopped frames ...); Q max 1.2, 112 switches" for one run's summary."""
    queue = summary.get("queue", {})
    tail = f"Q max {_number(queue.get('max'), 1)}, {summary.get('switches', 0)} switches"
    head = f"{summary.get('frames', 0)} frames, {policy}"
    if "overall" not in summary:
        return f"{head}: not scored (no ground truth); {tail}"
    sap = summary.get("streaming", {}).get("overall", {}).get("sAP50")
    per_regime = summary.get("per_regime", {})
    recalls = ", ".join(f"{g} {_number(per_regime[g]['timely']['recall'], 2)}" for g in REGIMES[1:] if g in per_regime)
    empty = [g for g in REGIMES[1:] if g not in per_regime]
    none = f" (no {' or '.join(empty)} frames)" if empty else ""
    return f"{head}: sAP50 {_number(sap)}; timely recall {recalls}{none}; {tail}"


def compare_headline(policies: dict[str, dict], frames: int | None) -> str:
    """ "6 policies on 570 frames: best sAP50 odn 0.461, then lyapunov 0.438 ..." (the top three)."""
    ranked = sorted(
        ((s.get("streaming", {}).get("overall", {}).get("sAP50"), name) for name, s in policies.items()),
        key=lambda x: -1.0 if x[0] is None else x[0],
        reverse=True,
    )
    top = ", ".join(f"{name} {_number(sap)}" for sap, name in ranked[:3])
    on = f" on {frames} frames" if frames else ""
    return f"{len(policies)} policies{on}; sAP50 highest first: {top}"
