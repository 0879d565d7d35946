"""The fast paths give the same results as the plain ones: highway-env's dynamics without its unread
observation, the render process beside the caller, the sensor effects and rigid flow against their
direct formulas, and ``flowdet run`` byte for byte with and without the render process."""

from __future__ import annotations

import dataclasses
import json
import multiprocessing

import cv2
import numpy as np
import pytest
import torch
from helpers import car, snapshot
from scipy.special import ndtri

from flowdet_plugin.common.processes import native_threads
from flowdet_plugin.runs.config import RunConfig
from flowdet_plugin.runs.run import run_scenario
from flowdet_plugin.sources.clip import SimulatedClip
from flowdet_plugin.sources.render_process import RenderProcessError
from renderers.flow import rigid_flow
from renderers.sensor_effects import SensorEffects
from scenarios.catalogue import load_scenario

SPEED_FIELDS = ("wall_ms_per_frame", "frames_per_second")


def _arrays(frames):
    return [(f.rgb, f.depth, f.instance_ids, f.flow, f.regime, json.dumps(f.to_record())) for f in frames]


def test_frames_from_the_render_process_equal_one_process_frames(small_spec):
    spec = small_spec("stop_and_go")
    kwargs = dict(seed=5, frames=9, with_flow=True, frame_step=2)
    here = _arrays(SimulatedClip(spec, **kwargs))
    remote_clip = SimulatedClip(spec, render_process=True, **kwargs)
    remote = _arrays(remote_clip)
    assert len(here) == len(remote) == 5
    for a, b in zip(here, remote):
        assert all(np.array_equal(x, y, equal_nan=True) for x, y in zip(a[:4], b[:4])) and a[4:] == b[4:]
    assert {"render", "simulation", "sensor_effects", "ground_truth"} <= set(remote_clip.clock.seconds)


def test_a_failing_render_process_is_raised_here_and_an_abandoned_one_ends(small_spec):
    with pytest.raises(RenderProcessError, match="unknown renderer 'nope'"):
        list(SimulatedClip(small_spec(), seed=1, frames=3, renderer="nope", render_process=True))
    frames = iter(SimulatedClip(small_spec(), seed=1, frames=40, render_process=True))
    next(frames)
    frames.close()  # the caller stops reading: the process is terminated, not left behind
    assert not [p for p in multiprocessing.active_children() if p.name == "flowdet-render"]


@pytest.mark.slow
def test_run_with_the_render_process_writes_the_same_bytes(tmp_path):
    """frames.jsonl byte for byte, summary.json but its wall-clock fields (model latency)."""
    outputs = {}
    for pipeline in (False, True):
        cfg = RunConfig(scenario="stop_and_go", frames=14, size="160x96", video=False, render_process=pipeline)
        summary = run_scenario(cfg, tmp_path / str(pipeline))
        assert summary["config"]["render_process"] is pipeline and summary["frames_per_second"] > 0
        for name in SPEED_FIELDS:
            summary.pop(name)
        summary["config"].pop("render_process")
        outputs[pipeline] = ((tmp_path / str(pipeline) / "frames.jsonl").read_bytes(), json.dumps(summary))
    assert outputs[False] == outputs[True]
    assert torch.get_num_threads() > 1 or torch.get_num_threads() == cv2.getNumThreads() == 1  # restored


def test_native_threads_are_restored_and_detections_do_not_depend_on_them():
    from flowdet_plugin.detectors.model import load_detector

    det = load_detector("tiny")
    image = np.random.default_rng(0).integers(0, 255, (192, 320, 3), dtype=np.uint8)
    before = torch.get_num_threads(), cv2.getNumThreads()
    with native_threads(1):
        assert torch.get_num_threads() == cv2.getNumThreads() == 1
        one = det.raw_outputs(det.prepare(image)[None])
    assert (torch.get_num_threads(), cv2.getNumThreads()) == before
    many = det.raw_outputs(det.prepare(image)[None])
    assert all(np.array_equal(a, b) for a, b in zip(one, many))


def _bilinear(image: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``image`` (float64) at the positions ``x``, ``y`` [px], bilinear, the border replicated."""
    h, w = image.shape[:2]
    x0, y0 = np.floor(x), np.floor(y)
    wx, wy = (x - x0)[..., None], (y - y0)[..., None]
    xs = [np.clip(x0 + d, 0, w - 1).astype(int) for d in (0, 1)]
    ys = [np.clip(y0 + d, 0, h - 1).astype(int) for d in (0, 1)]
    top = image[ys[0], xs[0]] * (1 - wx) + image[ys[0], xs[1]] * wx
    bottom = image[ys[1], xs[0]] * (1 - wx) + image[ys[1], xs[1]] * wx
    return top * (1 - wy) + bottom * wy


def _direct_effects(effects: SensorEffects, rgb, t, rng, flow):
    """The sensor model written out plainly in float64: every blur sample interpolated at its exact position, each
    noise value the Gaussian quantile of its uniform draw."""
    image = rgb.astype(np.float64)
    h, w = rgb.shape[:2]
    gx, gy = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    flow = np.nan_to_num(flow, nan=0.0)
    shutter = np.linspace(0.0, effects.blur_shutter, effects.blur_samples, dtype=np.float32)
    image = np.mean([_bilinear(image, gx + s * flow[..., 0], gy + s * flow[..., 1]) for s in shutter], axis=0)
    image *= effects.exposure_gain(t)
    uniform = (rng.integers(0, 65536, image.shape, dtype=np.uint16) + 0.5) / 65536
    image += effects.noise_sigma * ndtri(uniform)
    return np.clip(image + 0.5, 0, 255).astype(np.uint8)


def test_sensor_effects_follow_their_direct_formula():
    """To within what the fast path rounds: each blur sample to 8 bits and its position to 1/32 px."""
    rng = np.random.default_rng(4)
    rgb = cv2.GaussianBlur(rng.integers(0, 255, (48, 64, 3), dtype=np.uint8), (0, 0), 2.0)
    flow = rng.normal(0.0, 3.0, (48, 64, 2)).astype(np.float32)
    flow[5:9, 10:20] = np.nan
    effects = SensorEffects(noise_sigma=2.5, blur_shutter=0.4, blur_samples=5, exposure_amplitude=0.1)
    fast = effects.apply(rgb, 1.7, np.random.default_rng(9), backward_flow=flow).astype(int)
    direct = _direct_effects(effects, rgb, 1.7, np.random.default_rng(9), flow).astype(int)
    assert np.abs(fast - direct).max() <= 1 and np.mean(fast != direct) < 0.2
    no_blur = dataclasses.replace(effects, blur_shutter=0.0)
    assert np.abs(no_blur.apply(rgb, 1.7, np.random.default_rng(9), backward_flow=flow).astype(int) - fast).max() > 3


def test_blur_positions_are_rounded_alike_on_every_cpu():
    """The fixed-point maps the blur remaps with are the positions times 32 rounded half to even (what numpy's rint
    does on any CPU), ties and negative positions included."""
    rng = np.random.default_rng(1)
    x = rng.uniform(-40.0, 700.0, (64, 96)).astype(np.float32)
    y = rng.uniform(-40.0, 400.0, (64, 96)).astype(np.float32)
    x[:8] = (np.arange(96, dtype=np.float32) - 20.0) / 64.0  # exact ties between two 1/32 steps
    positions, fractions = cv2.convertMaps(x, y, cv2.CV_16SC2)
    qx, qy = (np.rint(c * np.float32(32)).astype(np.int32) for c in (x, y))
    assert np.array_equal(positions[..., 0], qx >> 5) and np.array_equal(positions[..., 1], qy >> 5)
    assert np.array_equal(fractions, ((qy & 31) << 5 | (qx & 31)).astype(np.uint16))


def test_sensor_noise_is_gaussian_at_its_sigma_and_new_in_every_frame():
    effects = SensorEffects(noise_sigma=3.0)
    grey, rng = np.full((96, 160, 3), 128, dtype=np.uint8), np.random.default_rng(2)
    a, b = (effects.apply(grey, 0.0, rng).astype(np.float64) - 128.0 for _ in range(2))
    assert abs(a.mean()) < 0.05 and abs(a.std() - 3.0) < 0.05  # rounding to 8 bits adds 1/12 to the variance
    assert abs(np.corrcoef(a.ravel(), b.ravel())[0, 1]) < 0.02
    assert abs(np.mean(np.abs(a) >= 7.0) - 0.0303) < 0.004  # the tails beyond 6.5 levels (2.17 sigma), rounded


def _direct_flow(depth, ids, cam_a, cam_b, poses_a, poses_b, rows: slice, cols: slice):
    """Each pixel of ``rows`` x ``cols`` to the world, moved with its vehicle, into camera B: one at a time."""
    flow = np.full((rows.stop - rows.start, cols.stop - cols.start, 2), np.nan)
    for i, r in enumerate(range(rows.start, rows.stop)):
        for j, c in enumerate(range(cols.start, cols.stop)):
            z = depth[r, c]
            ray = np.array([(c + 0.5 - cam_a.cx) / cam_a.fx, (r + 0.5 - cam_a.cy) / cam_a.fy, 1.0])
            point = np.append(ray * z, 1.0) if np.isfinite(z) else np.append(ray, 0.0)
            world = cam_a.camera_to_world @ point
            if ids[r, c] >= 0:
                if ids[r, c] not in poses_b:
                    continue
                world = poses_b[ids[r, c]] @ np.linalg.inv(poses_a[ids[r, c]]) @ world
            cam = cam_b.world_to_camera @ world
            if cam[2] > 0:
                flow[i, j] = (
                    cam_b.fx * cam[0] / cam[2] + cam_b.cx - c - 0.5,
                    cam_b.fy * cam[1] / cam[2] + cam_b.cy - r - 0.5,
                )
    return flow


def test_rigid_flow_equals_the_point_by_point_formula(renderer):
    a = snapshot([car(1, 20.0, 0.0, speed=5.0), car(2, 35.0, -3.5), car(3, 28.0, 3.5)], ego_speed=10.0, tick=0)
    b = snapshot([car(1, 20.4, 0.05, yaw=0.02), car(2, 35.0, -3.5)], ego_x=0.7, ego_speed=10.0, tick=1)
    out = renderer.render(a)
    cam_b = renderer.rig.camera_model(b.ego)
    poses = [{v.track_id: v.pose_matrix() for v in s.vehicles} for s in (a, b)]
    fast = rigid_flow(out.depth, out.instance_ids, out.camera, camera_b=cam_b, poses_a=poses[0], poses_b=poses[1])
    rows, cols = slice(80, 140), slice(100, 220)  # the cars, road and sky around them
    direct = _direct_flow(out.depth, out.instance_ids, out.camera, cam_b, *poses, rows, cols)
    sub, ids = fast[rows, cols], out.instance_ids[rows, cols]
    assert {1, 2, 3} <= set(np.unique(ids)) and np.isinf(out.depth[rows, cols]).any()  # cars, road and sky
    assert np.isnan(sub[ids == 3]).all()  # car 3 is gone in B
    np.testing.assert_allclose(sub, direct, atol=1e-5, equal_nan=True)
    # the blur's flow (every 2nd pixel each way) is the full flow at those pixels
    coarse = rigid_flow(
        out.depth, out.instance_ids, out.camera, camera_b=cam_b, poses_a=poses[0], poses_b=poses[1], step=2
    )
    np.testing.assert_array_equal(coarse, fast[::2, ::2])


def test_ground_truth_left_to_the_camera_half_gives_the_same_frame(small_spec):
    """The render process moves ground-truth extraction between the halves (GroundTruthBalance): same objects."""
    from flowdet_plugin.sources.clip import FrameMaker
    from flowdet_plugin.sources.world import ScenarioWorld

    spec = small_spec("dense_traffic")
    maker = FrameMaker(spec)
    frames = []
    for in_world in (True, False):
        world = ScenarioWorld(spec, 2, maker)
        for _ in range(3):
            world.step()
        tick = world.tick(3, ground_truth=in_world)
        assert (tick.objects is None) is not in_world
        frames.append(
            maker.finish(
                tick.out,
                tick.snap,
                None,
                index=3,
                seed=2,
                rng=np.random.default_rng(0),
                extras=tick.extras,
                objects=tick.objects,
            )
        )
        world.close()
    assert frames[0].to_record() == frames[1].to_record() and len(frames[0].objects) > 3
    assert np.array_equal(frames[0].rgb, frames[1].rgb)


@pytest.mark.slow
def test_render_and_compare_with_the_render_process_write_what_one_process_writes(tmp_path):
    from flowdet_plugin.cli import main
    from flowdet_plugin.runs.compare import compare_policies
    from flowdet_plugin.runs.config import CompareConfig

    scenario = tmp_path / "small.yaml"
    data = load_scenario("stop_and_go").model_dump(mode="json")
    data["camera"].update(width=160, height=96)
    scenario.write_text(__import__("yaml").safe_dump(data))
    for flag in ([], ["--one-process"]):
        assert main(["render", str(scenario), "--frames", "6", "--flow", "--out", str(tmp_path / f"r{len(flag)}")]) == 0
    files = [
        sorted(p.relative_to(d) for p in d.rglob("*") if p.suffix != ".mp4") for d in (tmp_path / "r0", tmp_path / "r1")
    ]
    assert files[0] == files[1] and len(files[0]) > 6
    assert all(
        (tmp_path / "r0" / f).read_bytes() == (tmp_path / "r1" / f).read_bytes()
        for f in files[0]
        if (tmp_path / "r0" / f).is_file() and f.name != "flowdet-manifest.json"
    )
    outputs = []
    for pipeline in (True, False):
        cfg = CompareConfig(scenario=str(scenario), frames=12, policies=["odn", "lyapunov"], render_process=pipeline)
        result = compare_policies(cfg)[0]
        result["config"].pop("render_process")
        outputs.append(json.dumps(result, sort_keys=True, default=str))
    assert outputs[0] == outputs[1]
