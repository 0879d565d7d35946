"""The timely ceiling against brute force on small hand-made clips, for both schedulers."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from flowdet_plugin.common.frame_time import first_frame_at
from flowdet_plugin.selection.config import SelectionConfig
from flowdet_plugin.selection.latency import LatencyProfile
from flowdet_plugin.selection.loop import SelectionLoop
from flowdet_plugin.selection.schedulers import make_scheduler
from flowdet_plugin.selection.selectors import ScriptedSelector
from flowdet_plugin.selection.timely_ceiling import timely_ceiling

FPS = 10.0
SERVICES = (2.41, 3.64)  # the paper's b: ODN, Hybrid


def _instance(seed: int, n: int = 8):
    rng = np.random.default_rng(seed)
    times = np.arange(n) / FPS
    cycles = np.column_stack([rng.uniform(0.1, 0.25, n), rng.uniform(0.2, 0.45, n)])  # [s]
    table = rng.integers(0, 4, (n, 2, n))  # found(i, a, j)
    return times, cycles, lambda i, a, j: int(table[i, a, j])


def _score(schedule, times, cycles, found, scheduler) -> tuple[float, tuple]:
    """What a per-frame schedule finds timely, with the exact scheduler; the choices actually made."""
    state, total, made = make_scheduler(scheduler, FPS, FPS, capacity=None), 0.0, []
    for i, t in enumerate(times):
        if not state.takes(t):
            state.skip(t)
            made.append(None)
            continue
        served = state.serve(t, cycles[i, schedule[i]], SERVICES[schedule[i]])
        j = first_frame_at(times, served.available_t)
        total += 0 if j is None else found(i, schedule[i], j)  # after the clip's end: late, nothing found
        made.append(schedule[i])
    return total, tuple(made)


@pytest.mark.parametrize("scheduler", ["fifo", "latest"])
@pytest.mark.parametrize("seed", range(6))
def test_the_optimum_lies_between_the_schedule_found_and_the_bound(scheduler, seed):
    times, cycles, found = _instance(seed)
    best = max(_score(s, times, cycles, found, scheduler)[0] for s in itertools.product((0, 1), repeat=len(times)))
    ceiling = timely_ceiling(
        times, cycles, SERVICES, found=found, scheduler=scheduler, w_fps=FPS, fps=FPS, bin_frames=0.05
    )
    assert ceiling.achieved <= best <= ceiling.upper + 1e-9
    assert ceiling.gap >= 0
    # the schedule is real: the exact scheduler, following it, finds what the ceiling says it found
    script = [a if a is not None else 0 for a in ceiling.schedule]
    assert _score(script, times, cycles, found, scheduler) == (ceiling.achieved, ceiling.schedule)


@pytest.mark.parametrize("scheduler", ["fifo", "latest"])
def test_with_fine_bins_the_ceiling_is_the_brute_force_optimum(scheduler):
    slack = 0.0
    for seed in range(12):
        times, cycles, found = _instance(seed, 9)
        best = max(_score(s, times, cycles, found, scheduler)[0] for s in itertools.product((0, 1), repeat=9))
        ceiling = timely_ceiling(
            times, cycles, SERVICES, found=found, scheduler=scheduler, w_fps=FPS, fps=FPS, bin_frames=0.01
        )
        assert ceiling.achieved == best, seed  # the rollout finds an optimal schedule on every clip
        assert ceiling.upper >= best and ceiling.gap == ceiling.upper - ceiling.achieved
        slack += ceiling.upper - best
    # fifo's bound is exact on all twelve clips; latest's is loose by 1 vehicle on one of them
    assert slack == {"fifo": 0.0, "latest": 1.0}[scheduler]


def test_a_result_available_after_the_clip_ended_finds_nothing_in_the_ceiling():
    times = np.arange(3) / FPS
    cycles = np.array([[0.05, 0.5], [0.05, 0.5], [0.05, 0.5]])  # hybrid (index 1) always lands after 0.2 s
    found = lambda i, a, j: 5 if a == 1 else 1  # noqa: E731 - hybrid would find more, had it arrived
    ceiling = timely_ceiling(
        times, cycles, SERVICES, found=found, scheduler="fifo", w_fps=FPS, fps=FPS, bin_frames=0.01
    )
    # odn on every frame; the last one's result (0.25 s) comes after the clip's end (0.2 s) and finds nothing
    assert ceiling.upper == ceiling.achieved == 2 and ceiling.schedule == (0, 0, 0)


def test_finer_bins_tighten_the_bound_and_the_bound_is_not_slack_on_these_clips():
    gaps = []
    for seed in range(6):
        times, cycles, found = _instance(seed)
        best = max(_score(s, times, cycles, found, "fifo")[0] for s in itertools.product((0, 1), repeat=len(times)))
        coarse = timely_ceiling(
            times, cycles, SERVICES, found=found, scheduler="fifo", w_fps=FPS, fps=FPS, bin_frames=0.5
        )
        fine = timely_ceiling(
            times, cycles, SERVICES, found=found, scheduler="fifo", w_fps=FPS, fps=FPS, bin_frames=0.01
        )
        assert fine.upper <= coarse.upper + 1e-9
        gaps.append(fine.upper - best)
    assert max(gaps) <= 1.0  # within one vehicle of brute force on every clip


def test_instant_results_make_the_ceiling_the_capture_optimum():
    times = np.arange(5) / FPS
    cycles = np.zeros((5, 2))  # available at capture: scored against its own frame
    table = {(i, a): v for i, row in enumerate([(1, 2), (3, 0), (0, 0), (2, 2), (1, 4)]) for a, v in enumerate(row)}
    found = lambda i, a, j: table[i, a] if j == i else 0  # noqa: E731 - found only on its own frame
    for scheduler in ("fifo", "latest"):
        ceiling = timely_ceiling(times, cycles, SERVICES, found=found, scheduler=scheduler, w_fps=FPS, fps=FPS)
        assert ceiling.upper == ceiling.achieved == 2 + 3 + 0 + 2 + 4


def test_the_ceiling_schedule_replays_through_the_selection_loop():
    times, cycles, found = _instance(3)
    ceiling = timely_ceiling(times, cycles, SERVICES, found=found, scheduler="latest", w_fps=FPS, fps=FPS)
    config = SelectionConfig()
    script = [a for a in ceiling.schedule if a is not None]
    loop = SelectionLoop(
        config,
        ScriptedSelector(config.actions, config.weights, script),
        "measured",
        profile=LatencyProfile(base_ms={"odn": 1.0, "hybrid": 1.0}),
        queue_capacity=None,
        scheduler="latest",
        fps=FPS,
    )
    made = []
    for i, t in enumerate(times):
        choice = loop.decide(t)
        if choice is None:
            made.append(loop.skip(t, i).action)
            continue
        made.append(
            loop.charge(
                choice, t, i, candidates=0, detections=0, used_flow=False, wall_s=cycles[i, choice.index]
            ).action
        )
    assert made == [config.actions[a].name if a is not None else "skipped" for a in ceiling.schedule]


def test_bad_ceiling_input_is_named():
    times, cycles, found = _instance(0)
    with pytest.raises(ValueError, match="bin_frames"):
        timely_ceiling(times, cycles, SERVICES, found=found, scheduler="latest", w_fps=FPS, fps=FPS, bin_frames=0.3)
    with pytest.raises(ValueError, match="scheduler"):
        timely_ceiling(times, cycles, SERVICES, found=found, scheduler="newest", w_fps=FPS, fps=FPS)
    with pytest.raises(ValueError, match="script"):
        ScriptedSelector(SelectionConfig().actions, SelectionConfig().weights, [0, 2])


def test_the_ceiling_record_rounds_to_a_thousandth_and_is_frozen():
    import dataclasses

    from flowdet_plugin.selection.timely_ceiling import TimelyCeiling

    ceiling = TimelyCeiling(upper=1000 / 3, achieved=1000 / 7, schedule=(0, None, 1), bin_frames=0.05)
    assert ceiling.to_record() == {"upper": 333.333, "achieved": 142.857, "gap": 190.476, "bin_frames": 0.05}
    with pytest.raises(dataclasses.FrozenInstanceError):
        ceiling.upper = 0.0


@pytest.mark.parametrize("scheduler", ["fifo", "latest"])
def test_cycles_of_whole_and_half_frames_land_lags_on_bin_edges_and_the_ceiling_still_holds(scheduler):
    """Cycles of 1, 1.5, 2, 2.5 and 3 frames put lags exactly on bin edges (under latest one of exactly 1 frame,
    skipped): the bound still bounds, and the schedule it guides is what the exact scheduler does."""
    for seed in range(8):
        rng = np.random.default_rng(100 + seed)
        n = 9
        times = np.arange(n) / FPS
        cycles = rng.choice([0.1, 0.15, 0.2, 0.25, 0.3], (n, 2))  # [s] at 10 fps
        table = rng.integers(0, 4, (n, 2, n))

        def found(i, a, j, table=table):
            return int(table[i, a, j])

        best = max(_score(s, times, cycles, found, scheduler)[0] for s in itertools.product((0, 1), repeat=n))
        ceiling = timely_ceiling(
            times, cycles, SERVICES, found=found, scheduler=scheduler, w_fps=FPS, fps=FPS, bin_frames=0.01
        )
        assert ceiling.achieved <= best <= ceiling.upper, seed  # a bound, and a real schedule below the optimum
        script = [a if a is not None else 0 for a in ceiling.schedule]
        assert _score(script, times, cycles, found, scheduler) == (ceiling.achieved, ceiling.schedule)
