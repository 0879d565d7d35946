"""Perception conditions by name: what the function under test sees in a suite's run.

``ground_truth`` (the true visible boxes, at once), ``none`` (nothing), ``ground_truth_delayed`` (the
true boxes with the default policy's latencies) or ``ground_truth_delayed:POLICY``, or a policy name
(that policy's detections, when they arrive). See ``closedloop/runner.py``.
"""

from __future__ import annotations

from flowdet_plugin.selection.config import DEFAULT_POLICY

DELAYED = "ground_truth_delayed"
FIXED_CONDITIONS = ("ground_truth", "none")


def condition(name: str) -> tuple[str, str]:
    """(the runner's perception condition, the policy that runs) of a perception condition's name."""
    if name in FIXED_CONDITIONS:
        return name, DEFAULT_POLICY
    if name == DELAYED or name.startswith(DELAYED + ":"):
        return DELAYED, name.partition(":")[2] or DEFAULT_POLICY
    return "detections", name
