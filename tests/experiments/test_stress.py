"""Stress (traffic density ramp) and soak (a long run for leaks) on tiny settings."""

from __future__ import annotations

import pytest

from flowdet_plugin.experiments.stress import SoakConfig, StressConfig, queue_slope, soak, stress


def test_queue_growth_rate_separates_a_growing_from_a_bounded_backlog():
    assert queue_slope([0.3 * k for k in range(40)]) == pytest.approx(0.3)
    assert abs(queue_slope([1.0, 0.6] * 20)) < 0.01


@pytest.mark.slow
def test_stress_reports_every_level_and_policy_with_both_latency_sources():
    data, md, figures = stress(StressConfig(levels=[6, 30], frames=12, policies=["odn", "hybrid"]))
    few, many = data["levels"]
    assert (few["vehicles"], many["vehicles"]) == (6, 30) and many["visible_per_frame"] > few["visible_per_frame"]
    assert many["pybullet_bodies"] > few["pybullet_bodies"] and few["rss_mb"] > 0
    for level in data["levels"]:
        assert set(level["stage_ms"]) == {"simulate_render_ground_truth", "odn", "hybrid"}
        odn, hybrid = level["policies"]["odn"]["model"], level["policies"]["hybrid"]["model"]
        assert (
            odn["queue_max"] == 0.0 and odn["stable"] and hybrid["queue_slope"] > 0.2 and not hybrid["stable"]
        )  # x24: Hybrid overflows
        assert hybrid["hybrid_share"] == 1.0 and set(level["policies"]["odn"]) == {"model", "measured"}
    assert "| 30 | odn | model |" in md and "levels" in figures


def test_the_measured_latency_is_the_deployed_networks_time_not_the_recordings(monkeypatch):
    from flowdet_plugin.experiments import stress as module

    calls = []

    def timed(actions, frames, c_th=0.5, *, warmup=3, device=None):
        calls.append(warmup)
        return {a.name: {"ms": [5.0 + 0.01 * i for i in range(len(frames))], "candidates": []} for a in actions}

    monkeypatch.setattr(module, "time_actions", timed)
    data, _, _ = stress(StressConfig(levels=[6], frames=12, policies=["odn"]))
    (level,) = data["levels"]
    assert calls == [0]  # every frame timed, the warm-up left out afterwards as for the replays
    assert level["stage_ms"]["odn"] == level["stage_ms"]["hybrid"] == pytest.approx(5.08)  # frames 5-11's median
    assert level["policies"]["odn"]["measured"]["queue_max"] == 0.0  # 5 ms x 24 keeps up with 15 fps


@pytest.mark.slow
def test_soak_samples_memory_and_bodies():
    data, md, _ = soak(SoakConfig(frames=25, size="160x96", sample_every=10, warmup=10))
    assert [s["frame"] for s in data["samples"]] == [0, 10, 20, 24]
    assert data["rss_growth_from_frame"] == 10 and data["bodies_max"] > 0 and "RSS growth" in md
