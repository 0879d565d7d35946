"""The model latency profile and its calibration."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from flowdet_plugin.selection.latency import LatencyProfile


def test_model_latency_profile_is_base_plus_per_candidate_times_platform_scale():
    profile = LatencyProfile(
        base_ms={"odn": 10.0, "hybrid": 14.0}, per_candidate_ms={"hybrid": 0.01}, platform_scale=5.0
    )
    assert profile.cycle_s("odn", 100) == pytest.approx(0.05)
    assert profile.cycle_s("hybrid", 100) == pytest.approx(5.0 * 15.0 / 1000)
    with pytest.raises(ValueError, match="no cost for action 'complex'"):
        profile.cycle_s("complex")
    with pytest.raises(ValidationError, match="have no base_ms"):
        LatencyProfile(base_ms={"odn": 1.0}, per_candidate_ms={"hybrid": 0.1})


def test_model_latency_needs_a_cost_for_every_action():
    from flowdet_plugin.perception.step import PerceptionStep

    with pytest.raises(ValueError, match="no cost for action 'hybrid'"):
        PerceptionStep(latency="model", profile=LatencyProfile(base_ms={"odn": 10.0}))
    with pytest.raises(ValueError, match="latency: expected"):
        PerceptionStep(latency="wallclock")


def test_latency_calibration_recovers_base_and_slope_despite_spikes():
    import numpy as np

    from flowdet_plugin.perception.calibrate import fit_line

    rng = np.random.default_rng(0)
    candidates = rng.integers(10, 300, 400)
    ms = 6.0 + 0.01 * candidates + rng.normal(0, 0.05, 400)
    ms[::25] += 40.0  # steal spikes
    fit = fit_line(candidates, ms)
    assert fit["base_ms"] == pytest.approx(6.0, abs=0.05) and fit["per_candidate_ms"] == pytest.approx(0.01, abs=3e-4)
    assert 0.03 <= fit["outlier_fraction"] <= 0.06 and fit["r2"] > 0.99
    flat = fit_line(candidates, 9.0 - 0.001 * candidates)  # cheaper with more candidates: no negative slope
    assert flat["per_candidate_ms"] == 0.0
