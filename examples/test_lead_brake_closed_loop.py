"""The closed-loop criteria from pytest: copy this file into your own test suite.

    pytest examples/test_lead_brake_closed_loop.py      # one held-out seed, about a minute

Each case drives lead_brake closed-loop (the ACC sees the lead only through flowdet's delayed
detections) and asserts the scenario's criteria; a failure lists the criteria it missed.
"""

from __future__ import annotations

import pytest

from flowdet_plugin.closedloop.criteria import evaluate, failures, measure
from flowdet_plugin.closedloop.runner import ClosedLoopConfig, run_closed_loop
from scenarios.catalogue import load_scenario


@pytest.mark.parametrize("seed", [3])
def test_lyapunov_passes_lead_brake(seed):
    trace, summary = run_closed_loop(ClosedLoopConfig(scenario="lead_brake", seed=seed, policy="lyapunov"))
    results = evaluate(load_scenario("lead_brake").criteria, measure(trace, summary))
    assert all(r.passed for r in results), failures(results)
