"""The two schedulers by hand: which frames are processed, when each result is available, what is skipped."""

from __future__ import annotations

import pytest

from flowdet_plugin.selection.config import SelectionConfig
from flowdet_plugin.selection.latency import LatencyProfile
from flowdet_plugin.selection.loop import SelectionLoop
from flowdet_plugin.selection.schedulers import FifoScheduler, LatestScheduler, make_scheduler

FPS = 10.0  # one frame every 0.1 s


def _latest_run(cycles_s: list[float]) -> list[tuple[int, float, float]]:
    """(frame, lag when taken [frames], available [s]) of every frame ``latest`` processes."""
    scheduler, out = LatestScheduler(FPS, FPS), []
    for i, cycle in enumerate(cycles_s):
        t = i / FPS
        if scheduler.takes(t):
            lag = scheduler.backlog
            out.append((i, lag, scheduler.serve(t, cycle, 1.0).available_t))
        else:
            scheduler.skip(t)
    return out


def test_latest_takes_the_newest_frame_when_the_processor_frees():
    # 250 ms cycles: frame 0 ends at 0.25 (frame 1 is overtaken by frame 2, captured 0.2), frame 2 starts at
    # 0.25 behind a lag of half a frame and ends at 0.5, exactly when frame 5 arrives: frames 3 and 4 skipped
    taken = _latest_run([0.25] * 7)
    assert [f for f, _, _ in taken] == [0, 2, 5]
    assert [lag for _, lag, _ in taken] == pytest.approx([0.0, 0.5, 0.0])
    assert [a for _, _, a in taken] == pytest.approx([0.25, 0.5, 0.75])


def test_latest_processes_every_frame_when_each_cycle_is_shorter_than_a_frame():
    taken = _latest_run([0.06, 0.09, 0.02, 0.099])
    assert [f for f, _, _ in taken] == [0, 1, 2, 3] and all(lag == 0.0 for _, lag, _ in taken)
    assert [a for _, _, a in taken] == pytest.approx([0.06, 0.19, 0.22, 0.399])


def test_latest_counts_skipped_frames_and_never_waits_a_frame():
    scheduler, taken = LatestScheduler(FPS, FPS), []
    for i in range(20):
        t = i / FPS
        if scheduler.takes(t):
            assert scheduler.backlog < 1.0  # the selector never sees a frame that waited behind another
            scheduler.serve(t, 0.33, 1.0)
            taken.append(i)
        else:
            scheduler.skip(t)
    # 0.33 s cycles end at 0.33, 0.66, 0.99, 1.32 (frame 12 at 1.2 is overtaken by frame 13 at 1.3), ...
    assert taken == [0, 3, 6, 9, 13, 16, 19]
    assert scheduler.skipped == 13 and scheduler.dropped == 0


def test_fifo_processes_every_frame_behind_its_queue():
    scheduler = FifoScheduler(FPS, FPS, None)
    served = []
    for i in range(3):
        assert scheduler.takes(i / FPS)
        served.append(scheduler.serve(i / FPS, 0.25, 2.0))  # a = 2.5 frames, b = 2: Q grows 0.5 per frame
    assert [s.backlog_after for s in served] == pytest.approx([0.5, 1.0, 1.5])
    # b = 2 frames in flight: the processor accepts a frame every 0.25 / 2 s, so frame 1 (captured 0.1) starts at
    # 0.125 and frame 2 (0.2) at 0.25; each result is out 0.25 s after its start
    assert [s.available_t for s in served] == pytest.approx([0.25, 0.125 + 0.25, 0.25 + 0.25])


def test_fifo_results_leave_when_the_processor_finishes_them_out_of_order_after_a_long_cycle():
    scheduler = FifoScheduler(FPS, FPS, None)
    long = scheduler.serve(0.0, 0.4, 2.0)  # starts 0, out at 0.4; the next frame is accepted at 0.2
    short = scheduler.serve(0.1, 0.1, 2.0)  # waits until 0.2, out at 0.3: before the earlier frame's result
    assert (long.available_t, short.available_t) == pytest.approx((0.4, 0.3))
    assert scheduler.start_t(0.2) == pytest.approx(0.25)  # 0.2 + 0.1 / 2


def test_a_slowdown_scales_the_modelled_cycle_at_the_moment_the_processor_starts_the_frame():
    profile = LatencyProfile(base_ms={"odn": 100.0, "hybrid": 200.0})
    slower_after_1s = lambda t: 2.0 if t >= 1.0 else 1.0  # noqa: E731
    loop = SelectionLoop(
        SelectionConfig(),
        "odn",
        "model",
        profile=profile,
        queue_capacity=None,
        scheduler="fifo",
        fps=FPS,
        slowdown=slower_after_1s,
    )
    latencies = []
    for i in range(14):
        choice = loop.decide(i / FPS)
        latencies.append(
            loop.charge(choice, i / FPS, i, candidates=0, detections=0, used_flow=False, wall_s=None).latency_ms
        )
    # odn serves b = 2.41 per cycle: it keeps up, so each frame starts at its capture; from 1 s on it is 2x slower
    assert latencies == pytest.approx([100.0] * 10 + [200.0] * 4)
    assert loop.estimates[0].cycle_s == pytest.approx((10 * 0.1 + 4 * 0.2) / 14)  # the selector sees its own cycles


def test_a_skipped_frame_has_a_record_without_cost_or_result():
    profile = LatencyProfile(base_ms={"odn": 250.0, "hybrid": 400.0})
    loop = SelectionLoop(
        SelectionConfig(), "odn", "model", profile=profile, queue_capacity=None, scheduler="latest", fps=FPS
    )
    decisions = []
    for i in range(4):
        choice = loop.decide(i / FPS)
        decisions.append(
            loop.skip(i / FPS, i)
            if choice is None
            else loop.charge(choice, i / FPS, i, candidates=0, detections=0, used_flow=False, wall_s=None)
        )
    assert [d.action for d in decisions] == ["odn", "skipped", "odn", "skipped"]
    skipped = decisions[1]
    assert skipped.skipped and skipped.available_t is None and skipped.latency_ms == 0.0
    assert skipped.backlog_before == pytest.approx(1.5) and loop.scheduler.skipped == 2


def test_bad_scheduler_names_and_rates_are_named():
    with pytest.raises(ValueError, match="scheduler: expected one of fifo, latest, got 'newest'"):
        make_scheduler("newest", FPS, FPS)
    for rate in (0.0, -1.0):
        with pytest.raises(ValueError, match="fps"):
            LatestScheduler(FPS, rate)
        with pytest.raises(ValueError, match="fps"):
            FifoScheduler(FPS, rate, None)
    slow = FifoScheduler(FPS, 0.5, None)  # any positive rate, however slow, is a rate
    assert LatestScheduler(FPS, 0.5).overflows == 0 and slow.overflows == 0
    assert slow.serve(0.0, 0.1, 0.5).available_t == pytest.approx(0.1)  # b = 0.5 frames per cycle is a service
    with pytest.raises(ValueError, match="service"):
        slow.serve(2.0, 0.1, 0.0)
    with pytest.raises(ValueError, match="scheduler"):
        SelectionLoop(
            SelectionConfig(),
            "odn",
            "model",
            profile=LatencyProfile(base_ms={"odn": 1, "hybrid": 2}),
            queue_capacity=None,
            scheduler="x",
        )


def test_latest_reports_arrivals_and_the_lag_at_the_next_frame():
    scheduler = LatestScheduler(30.0, FPS)  # arrivals counted at w_fps = 30, frames timed at 10 fps
    assert (scheduler.backlog, scheduler.dropped, scheduler.skipped) == (0.0, 0.0, 0)
    assert scheduler.takes(0.0)
    served = scheduler.serve(0.0, 0.25, 1.0)
    assert served.arrivals == pytest.approx(7.5) and served.available_t == pytest.approx(0.25)
    assert served.backlog_after == pytest.approx(1.5)  # free at 0.25, the next frame arrives at 0.1
    assert not scheduler.takes(0.1) and scheduler.backlog == pytest.approx(1.5)
    assert scheduler.skip(0.1) == pytest.approx(0.5) and scheduler.skipped == 1  # lag at frame 2 (0.2 s)
    assert scheduler.takes(0.2) and scheduler.serve(0.2, 0.0, 1.0).available_t == pytest.approx(0.25)  # 0 s is fine
    with pytest.raises(ValueError, match="cycle time"):
        scheduler.serve(0.3, -0.01, 1.0)


def test_fifo_exposes_its_queue_and_refuses_to_skip():
    import dataclasses

    scheduler = make_scheduler("fifo", FPS, FPS, capacity=1.0)
    assert isinstance(scheduler, FifoScheduler) and isinstance(make_scheduler("latest", FPS, FPS), LatestScheduler)
    assert (scheduler.backlog, scheduler.dropped, scheduler.skipped, scheduler.overflows) == (0.0, 0.0, 0, 0)
    served = scheduler.serve(0.0, 0.5, 2.0)  # 5 frames arrive, 2 served: 3 waiting, 2 beyond the capacity
    assert scheduler.backlog == served.backlog_after == 1.0 and scheduler.dropped == pytest.approx(2.0)
    assert scheduler.overflows == 1  # the cycle that overflowed
    with pytest.raises(RuntimeError, match="every frame"):
        scheduler.skip(0.1)
    with pytest.raises(dataclasses.FrozenInstanceError):
        served.available_t = 0.0


def test_the_selector_is_told_the_processors_wait_and_the_timely_horizon_starts_from_it():
    from flowdet_plugin.selection.config import DppWeights, paper_actions
    from flowdet_plugin.selection.selectors import TimelyLyapunovSelector

    profile = LatencyProfile(base_ms={"odn": 400.0, "hybrid": 600.0})
    selector = TimelyLyapunovSelector(paper_actions(), DppWeights(V=3.0, w_fps=FPS))
    loop = SelectionLoop(
        SelectionConfig(), selector, "model", profile=profile, queue_capacity=None, scheduler="fifo", fps=FPS
    )
    for i in range(3):  # odn: 0.4 s cycles, b = 2.41 in flight: accepted every 0.166 s against frames every 0.1 s
        t = i / FPS
        loop.charge(loop.decide(t), t, i, candidates=0, detections=0, used_flow=False, wall_s=None)
    t = 0.3
    loop.decide(t)
    wait = loop.scheduler.start_t(t) - t
    assert wait == pytest.approx(3 * 0.4 / 2.41 - 0.3) and wait > 0
    assert selector.wait_s(loop.scheduler.backlog) == pytest.approx(wait)  # the processor's wait, not Q / w_fps
    assert loop.scheduler.backlog / FPS != pytest.approx(wait)
    selector.reset()
    assert selector.wait_s(2.0) == pytest.approx(2.0 / FPS)  # untold: the queue's wait
