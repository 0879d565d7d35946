import cv2
import numpy as np
from helpers import car, snapshot

from renderers.flow import rigid_flow, vehicle_poses


def _flow(renderer, a, b):
    out = renderer.render(a)
    flow = rigid_flow(
        out.depth,
        out.instance_ids,
        out.camera,
        camera_b=renderer.rig.camera_model(b.ego),
        poses_a=vehicle_poses(a.vehicles),
        poses_b=vehicle_poses(b.vehicles),
    )
    return out, flow


def test_static_scene_gives_zero_flow(renderer):
    snap = snapshot([car(1, 20.0), car(2, 40.0, 3.5)])
    _, flow = _flow(renderer, snap, snapshot(snap.vehicles, tick=1))
    assert np.isfinite(flow).all() and np.abs(flow).max() < 1e-6


def test_moving_vehicle_pixels_carry_its_motion(renderer):
    a = snapshot([car(1, 20.0, 0.0), car(2, 25.0, 3.5)])
    b = snapshot([car(1, 20.0, 0.0), car(2, 25.0, 2.5)], tick=1)  # car 2 moves 1 m to the right
    out, flow = _flow(renderer, a, b)
    mover, still = out.instance_ids == 2, out.instance_ids != 2
    assert mover.sum() > 100
    assert np.all(flow[mover][:, 0] > 5.0)  # 1 m at ~25 m with f ~ 228 px -> ~9 px to the right
    assert np.abs(flow[still]).max() < 1e-6


def test_flow_warps_next_frame_onto_this_one_and_agrees_with_dis(renderer):
    a = snapshot([car(1, 15.0, 0.0, speed=1.0), car(2, 30.0, 3.5)], ego_x=0.0, ego_speed=1.0)
    b = snapshot([car(1, 15.1, 0.0, speed=1.0), car(2, 30.0, 3.5)], ego_x=0.1, ego_speed=1.0, tick=1)
    out_a, flow = _flow(renderer, a, b)
    img_a = cv2.cvtColor(out_a.rgb, cv2.COLOR_RGB2GRAY).astype(np.float32)
    img_b = cv2.cvtColor(renderer.render(b).rgb, cv2.COLOR_RGB2GRAY).astype(np.float32)
    h, w = img_a.shape
    gx, gy = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    warped = cv2.remap(img_b, gx + flow[..., 0], gy + flow[..., 1], cv2.INTER_LINEAR)
    inner = (slice(10, h - 10), slice(10, w - 10))
    assert np.abs(warped - img_a)[inner].mean() < 0.6 * np.abs(img_b - img_a)[inner].mean()

    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    est = dis.calc(img_a.astype(np.uint8), img_b.astype(np.uint8), None)
    mag = np.linalg.norm(flow, axis=-1)
    small = (mag > 0.3) & (mag < 3.0) & (out_a.depth < 60)  # textured road and vehicles, a few px
    small[:10], small[-10:], small[:, :10], small[:, -10:] = False, False, False, False
    assert small.sum() > 1000
    epe = np.linalg.norm(est - flow, axis=-1)[small]
    assert np.median(epe) < 1.0
