"""Action sets by name, detectors at other input sizes, the scene-motion estimate and the timely utility."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from flowdet_plugin.selection.action_sets import ACTION_SETS, action_set
from flowdet_plugin.selection.config import Action, DppWeights
from flowdet_plugin.selection.estimates import ActionEstimate
from flowdet_plugin.selection.operating_point import operating_setup
from flowdet_plugin.selection.registry import make_selector
from flowdet_plugin.selection.scene_motion import SceneMotion, pair_rates
from flowdet_plugin.selection.selectors import TimelyLyapunovSelector


def test_the_named_sets_and_their_costs():
    assert [a.name for a in action_set("paper")] == ["odn", "hybrid"]
    assert [a.name for a in action_set("sizes")] == ["odn_320", "odn", "odn_640", "odn_800"]
    assert [a.input_size for a in action_set("sizes")] == [(320, 192), (480, 288), (640, 384), (800, 480)]
    assert [a.name for a in action_set("full")] == [*(a.name for a in action_set("sizes")), "hybrid", "complex"]
    with pytest.raises(ValueError, match=r"actions: unknown set 'big'; choose from paper, sizes, full"):
        action_set("big")
    # every action of every set has a modelled cost; the load grows with the input's pixels
    for name in ACTION_SETS:
        setup = operating_setup(15.0, actions=name)
        point = setup.point
        assert set(point.loads) == {a.name for a in action_set(name)}
    loads = operating_setup(15.0, actions="sizes").point.loads
    assert loads["odn_320"] < loads["odn"] < loads["odn_640"] < loads["odn_800"]
    assert loads["odn"] == pytest.approx(0.8963, abs=1e-4)  # the paper pair's operating point stays
    with pytest.raises(ValueError, match=r"platform paper-cpu has costs for odn, hybrid only, not for odn_320"):
        operating_setup(15.0, platform="paper-cpu", actions="sizes")


def test_an_action_input_size_is_validated():
    with pytest.raises(ValidationError, match="input_size: expected positive"):
        Action(name="x", service=1.0, input_size=(0, 192))
    from flowdet_plugin.perception.step import action_runners

    with pytest.raises(ValueError, match=r"action 'odd': input size 500x300: .*stride 8 does not divide"):
        action_runners([Action(name="odd", service=1.0, input_size=(500, 300))], 0.5, "cpu")


def test_a_detector_at_another_input_size_shares_its_weights_and_maps_boxes_back():
    from flowdet_plugin.detectors.registry import open_detector

    tiny = open_detector("tiny", "cpu")
    big = tiny.at_input_size((800, 480))
    assert tiny.at_input_size(None) is tiny and tiny.at_input_size((640, 384)) is tiny
    assert big.net is tiny.net and big.name == "tiny@800x480"
    assert (big.layout.input_width, big.layout.input_height) == (800, 480)
    assert (tiny.layout.input_width, tiny.layout.input_height) == (640, 384)  # the original is untouched
    rgb = np.zeros((384, 640, 3), np.uint8)
    rgb[150:230, 250:390] = (200, 30, 30)  # a block: whatever it finds lies in the frame's pixels
    grids = big.dense(rgb)
    assert [g.boxes.shape[:2] for g in grids] == [(60, 100), (30, 50), (15, 25)]
    assert grids[0].boxes[..., 2].max() <= 640 * 2  # boxes in frame pixels, not the 800 px input


def test_pair_rates_by_hand():
    prev = np.array([[100.0, 100.0, 140.0, 120.0], [300.0, 50.0, 310.0, 60.0]])
    new = np.array([[110.0, 100.0, 150.0, 120.0], [600.0, 300.0, 610.0, 310.0]])  # one moved 10 px, one is new
    rates = pair_rates(prev, new, 0.5)
    assert rates == pytest.approx([10.0 / 40.0 / 0.5])  # x = dcx / w = 0.25 over 0.5 s; the far one unpaired
    grown = np.array([[95.0, 95.0, 145.0, 125.0]])  # same centre, 1.25x the width, 1.5x the height
    assert pair_rates(prev[:1], grown, 1.0) == pytest.approx([0.5])  # the largest relative change: |dh| / h
    assert pair_rates(prev, new, 0.0).size == 0 and pair_rates(prev[:0], new, 1.0).size == 0


def test_scene_motion_turns_the_recent_rates_into_the_share_still_matched():
    motion = SceneMotion(window=4, jitter=0.0)
    assert motion.rate == 0.0 and motion.kept_fraction(1.0) == 1.0  # nothing seen: a still scene
    slow = np.array([[100.0, 100.0, 140.0, 120.0]])  # x = 0.1 per 0.1 s: 1 / s
    fast = np.array([[400.0, 100.0, 440.0, 120.0]])  # x = 0.4 per 0.1 s: 4 / s
    for k in range(6):
        motion.observe(0.1 * k, np.concatenate([slow + [4.0 * k, 0, 4.0 * k, 0], fast + [16.0 * k, 0, 16.0 * k, 0]]))
    assert motion.rate == pytest.approx(2.5)  # the window's median: two pairs of each
    assert motion.kept_fraction(0.0) == 1.0
    assert motion.kept_fraction(0.05) == 1.0  # both shift <= 1/3 of a box
    assert motion.kept_fraction(0.2) == 0.5  # only the slow one
    assert motion.kept_fraction(0.5) == 0.0
    motion.reset()
    assert motion.rate == 0.0 and motion.kept_fraction(0.5) == 1.0
    with pytest.raises(ValueError, match="scene motion window"):
        SceneMotion(window=0)


def _two(fast_cycle: float, slow_cycle: float):
    actions = [
        Action(name="small", service=1.0, match_yield=0.6, expected_precision=0.9),
        Action(name="large", service=1.0, match_yield=1.5, expected_precision=0.9),
    ]
    est = [ActionEstimate(fast_cycle), ActionEstimate(slow_cycle)]
    return actions, est


def test_the_timely_utility_prefers_the_faster_action_when_the_scene_moves():
    actions, est = _two(0.05, 0.3)
    sel = make_selector("lyapunov_timely", actions, DppWeights(V=1.0, w_fps=15.0))
    box = np.array([[100.0, 100.0, 140.0, 120.0]])
    for k in range(3):  # a still scene, 10 detections per result from "small"
        sel.observe_result(0.1 * k, 0, np.repeat(box, 10, 0))
    choice = sel.choose(0.0, est)
    scene = 10 * 0.9 / 0.6  # odn-equivalent matches: detections x precision / yield
    assert choice.performance == pytest.approx((0.6 * scene, 1.5 * scene))  # still: no discount
    assert choice.index == 1  # the one that sees more
    sel.reset()
    for k in range(6):  # now everything moves 8 px per 0.1 s: x = 0.2 per 0.1 s, 2 / s
        sel.observe_result(0.1 * k, 0, np.repeat(box + [8.0 * k, 0, 8.0 * k, 0], 10, 0))
    choice = sel.choose(0.0, est)
    # horizons 1.5 x 0.05 s (shift 0.15 <= 1/3: kept) and 1.5 x 0.3 s (0.9: lost)
    assert choice.performance == pytest.approx((0.6 * scene, 0.0)) and choice.index == 0
    assert sel.decision_flops == (11 + 7) * 2 + 2


def test_the_timely_horizon_counts_the_wait_behind_the_queue():
    actions, est = _two(0.1, 0.1)
    sel = make_selector("lyapunov_timely", actions, DppWeights(V=1.0, w_fps=10.0))
    box = np.array([[100.0, 100.0, 140.0, 120.0]])
    for k in range(3):  # x = 0.2 per 0.1 s, less the jitter 0.09: 1.1 / s
        sel.observe_result(0.1 * k, 1, box + [8.0 * k, 0, 8.0 * k, 0])
    now, later = sel.choose(0.0, est), sel.choose(5.0, est)  # Q = 5 frames at 10 fps: 0.5 s more to wait
    scene = 1 * 0.9 / 1.5  # one detection of "large": precision over yield
    assert now.performance[1] == pytest.approx(1.5 * scene)  # h = 0.15 s: shift 0.165 of a box, kept
    assert later.performance[1] == 0.0  # h = 0.65 s: shift 0.715, lost
    assert sel.motion.jitter == 0.09 and pair_rates(box, box + [8.0, 0, 8.0, 0], 0.1, jitter=0.09) == pytest.approx(
        [1.1]
    )


def test_pair_rates_pair_only_plausible_boxes():
    box = np.array([[100.0, 100.0, 140.0, 120.0]])  # 40 x 20 px: size sqrt(800) = 28.28 px
    size = np.sqrt(800.0)
    at = lambda dx, dy=0.0: box + [dx, dy, dx, dy]  # noqa: E731
    assert pair_rates(box, at(1.5 * size), 1.0) == pytest.approx([1.5 * size / 40.0])  # 1.5 sizes away: paired
    assert pair_rates(box, at(1.6 * size), 1.0).size == 0  # farther: another vehicle
    assert pair_rates(box, at(0.0, 4.0), 1.0) == pytest.approx([4.0 / 20.0])  # vertical shift over the height
    wide = np.array([[90.0, 100.0, 150.0, 120.0]])  # 1.5x the width, same centre
    assert pair_rates(box, wide, 1.0) == pytest.approx([0.5])
    for w_factor in (2.0, 2.5, 0.5):  # sides within a factor 2 only (open bounds)
        half = 20.0 * w_factor
        other = np.array([[120.0 - half, 100.0, 120.0 + half, 120.0]])
        assert pair_rates(box, other, 1.0).size == 0, w_factor
    for h_factor in (2.0, 2.5, 0.5):  # likewise the heights
        half = 10.0 * h_factor
        other = np.array([[100.0, 110.0 - half, 140.0, 110.0 + half]])
        assert pair_rates(box, other, 1.0).size == 0, h_factor
    speck = np.array([[100.0, 100.0, 100.8, 100.8]])  # a sub-pixel box still pairs with itself moved
    assert pair_rates(speck, speck + [0.2, 0.0, 0.2, 0.0], 1.0) == pytest.approx([0.25])
    flat = np.array([[100.0, 100.0, 100.0, 120.0]])  # zero width: no size to compare
    assert pair_rates(flat, box, 1.0).size == 0 and pair_rates(box, flat, 1.0).size == 0
    assert pair_rates(np.concatenate([flat, box]), at(2.0), 1.0) == pytest.approx([2.0 / 40.0])


def test_scene_motion_window_defaults_and_cost():
    motion = SceneMotion()
    assert motion.window == 100 and SceneMotion(window=1).window == 1
    boxes = np.array([[100.0, 100.0, 140.0, 120.0], [300.0, 100.0, 340.0, 120.0]])
    motion.observe(0.0, boxes)
    motion.observe(0.1, np.concatenate([boxes, boxes[:1] + [200.0, 0, 200.0, 0]]))
    assert motion.pairing_flops == 20 * 2 * 3


def test_the_timely_horizon_and_the_scene_window_by_hand():
    actions, _ = _two(0.2, 0.2)
    sel = make_selector("lyapunov_timely", actions, DppWeights(V=1.0, w_fps=10.0))
    box = np.array([[100.0, 100.0, 140.0, 120.0]])
    for k in range(3):  # 1.1 / s after the jitter
        sel.observe_result(0.1 * k, 1, box + [8.0 * k, 0, 8.0 * k, 0])
    est = [ActionEstimate(0.2), ActionEstimate(0.2)]
    assert sel.choose(0.0, est).performance[1] > 0  # h = 1.5 x 0.2 = 0.3 s: shift 0.33 <= 1/3, kept
    assert sel.choose(0.5, est).performance[1] == 0.0  # + 0.05 s behind half a frame of queue: lost
    quick = [ActionEstimate(0.1), ActionEstimate(0.1)]
    assert sel.choose(1.0, quick).performance[1] > 0  # 0.1 s behind a frame at 10 fps, then 0.15 s: 0.275, kept
    window = make_selector("lyapunov_timely", actions, DppWeights(V=1.0, w_fps=10.0))
    window.observe_result(0.0, 1, np.repeat(box, 100, 0))  # an old crowded result, then 30 with one box
    for k in range(1, 31):
        window.observe_result(0.1 * k, 1, box)
    assert window.choose(0.0, est).performance[1] == pytest.approx(1.5 * (0.9 / 1.5))  # only the last 30 count
    short = TimelyLyapunovSelector(actions, DppWeights(V=1.0, w_fps=10.0), window=2)
    for n in (10, 1, 1):
        short.observe_result(0.0, 1, np.repeat(box, n, 0))
    assert short.choose(0.0, est).performance[1] == pytest.approx(1.5 * (0.9 / 1.5))  # the 10 fell out


def test_a_reset_scene_motion_has_no_cost_left():
    motion = SceneMotion()
    box = np.array([[100.0, 100.0, 140.0, 120.0]])
    motion.observe(0.0, box)
    motion.observe(0.1, box)
    assert motion.pairing_flops == 20
    motion.reset()
    assert motion.pairing_flops == 0


@pytest.mark.slow
def test_eval_detector_scores_several_input_sizes_on_one_pass_of_the_same_frames(tmp_path):
    import json

    from flowdet_plugin.cli import main

    out = tmp_path / "sizes"
    argv = ["eval-detector", "--model", "tiny", "--seed", "4", "--frames", "2", "--out", str(out)]
    assert main([*argv, "--input-size", "320x192", "640x384"]) == 0
    small = json.loads((out / "tiny_320x192" / "metrics.json").read_text())
    trained = json.loads((out / "tiny" / "metrics.json").read_text())
    assert small["model"] == "tiny@320x192" and trained["model"] == "tiny"
    assert small["overall"]["images"] == trained["overall"]["images"] == 4  # 2 frames of 2 clips, for both
    assert {"easy", "moderate", "hard"} == set(trained["per_difficulty"])
    alone = tmp_path / "alone"
    assert main([*argv[:-1], str(alone)]) == 0  # one size: the folder itself, as before
    assert json.loads((alone / "metrics.json").read_text())["overall"] == trained["overall"]


def test_match_yields_by_hand():
    from flowdet_plugin.perception.calibrate import match_yields
    from flowdet_plugin.selection.replay import FrameOutcomes
    from flowdet_plugin.types import Detections

    def dets(boxes):
        b = np.asarray(boxes, np.float32).reshape(-1, 4)
        z = np.zeros(len(b), np.int64)
        return Detections(
            boxes=b,
            scores=np.full(len(b), 0.9, np.float32),
            class_ids=z,
            grid=z,
            cells=np.zeros((len(b), 2), np.int64),
            anchors=z,
            class_names=("car",),
        )

    truth = np.array([[0.0, 0.0, 10.0, 10.0], [20.0, 0.0, 30.0, 10.0]])
    frame = FrameOutcomes(
        t=0.0,
        index=0,
        regime="moving",
        ego_speed=10.0,
        required=truth,
        ignore=np.array([[70.0, 70.0, 80.0, 80.0]]),  # an ignored region: a detection there counts for nothing
        outcomes=(
            (dets(truth[:1]), 1, False),  # odn: one of two
            (dets([*truth, [50.0, 50.0, 60.0, 60.0], [70.0, 70.0, 80.0, 80.0]]), 4, False),  # big: both, a false one
        ),
    )
    y = match_yields([frame, frame], ["odn", "big"])
    assert y["odn"] == {"detections_per_frame": 1.0, "matches_per_frame": 1.0, "precision": 1.0, "match_yield": 1.0}
    assert y["big"] == {"detections_per_frame": 3.0, "matches_per_frame": 2.0, "precision": 0.6667, "match_yield": 2.0}
    with pytest.raises(ValueError, match="reference action 'odn' is not among"):
        match_yields([frame], ["a", "b"])
