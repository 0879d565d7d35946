import numpy as np
from helpers import RIG, car, snapshot

from renderers.ground_truth import extract_ground_truth, project_parts


def _gt(renderer, snap):
    out = renderer.render(snap)
    return out, extract_ground_truth(out.camera, snap.ego, out.vehicles, instance_ids=out.instance_ids)


def test_unoccluded_mask_box_matches_projected_geometry(renderer):
    snap = snapshot([car(1, 20.0, 2.0, yaw=0.3), car(2, 35.0, -5.0, model=("truck", "box_truck", 8.5, 2.45, 3.3))])
    out, objects = _gt(renderer, snap)
    assert len(objects) == 2
    for obj, vehicle in zip(sorted(objects, key=lambda o: o.track_id), snap.vehicles):
        # independent projection of the vehicle's parts, not the renderer's mask
        pts = np.concatenate(project_parts(out.camera, vehicle))
        projected = (*pts.min(axis=0), *pts.max(axis=0))
        assert obj.truncation == 0.0 and obj.visible_fraction > 0.97
        assert np.abs(np.array(obj.visible_box) - np.array(projected)).max() <= 2.0


def test_hidden_vehicle_has_partial_visibility_and_box_inside_amodal(renderer):
    snap = snapshot([car(1, 15.0, 0.0), car(2, 28.0, 0.6, model=("car", "van", 5.2, 2.0, 2.0))])
    _, objects = _gt(renderer, snap)
    by_id = {o.track_id: o for o in objects}
    assert by_id[1].visible_fraction > 0.97
    assert 0.0 < by_id[2].visible_fraction < 0.9
    for o in objects:
        x0, y0, x1, y1 = o.visible_box
        a0, b0, a1, b1 = o.amodal_box
        assert x0 >= a0 - 1 and y0 >= b0 - 1 and x1 <= a1 + 1 and y1 <= b1 + 1


def test_truncated_vehicle_and_out_of_frustum(renderer):
    snap = snapshot([car(1, 6.0, 4.0), car(2, -20.0, 0.0), car(3, 400.0, 0.0)])
    _, objects = _gt(renderer, snap)
    assert [o.track_id for o in objects] == [1]
    assert objects[0].truncation > 0.1 and objects[0].amodal_box[0] == 0.0


def test_ignore_flag_for_tiny_objects(renderer):
    _, objects = _gt(renderer, snapshot([car(1, 200.0, 0.0)]))
    assert len(objects) == 1 and objects[0].ignore


def test_distance_and_relative_motion(renderer):
    snap = snapshot([car(1, 30.0, 0.0, speed=5.0)], ego_speed=10.0)
    _, (obj,) = _gt(renderer, snap)
    cam_pos = RIG.camera_model(snap.ego).camera_to_world[:3, 3]
    assert abs(obj.distance - np.linalg.norm(np.array([30.0, 0.0, 1.45 / 2]) - cam_pos)) < 1e-6
    assert abs(obj.relative_velocity[0] + 5.0) < 1e-6 and obj.range_rate < -4.9


def test_bodies_are_pooled_and_reused_as_vehicles_come_and_go(renderer):
    from dataclasses import replace

    counts = []
    for step in range(40):
        first_id = 5 * step  # every frame: five new vehicles (new ids), the old ones gone
        paint = (0.8, 0.1, 0.1) if step % 2 else (0.1, 0.25, 0.7)  # red and blue frames alternate
        vehicles = [replace(car(first_id + k, 12.0 + 8 * k, 3.0 * (k % 2)), colour=paint) for k in range(5)]
        out = renderer.render(snapshot(vehicles, tick=step))
        counts.append(renderer.body_count)
        assert set(np.unique(out.instance_ids)) - {-1} <= {first_id + k for k in range(5)}
        r, _, b = out.rgb[out.instance_ids == first_id].mean(axis=0)
        assert (r > b) == (step % 2 == 1)  # a reused body takes its new vehicle's colour
    assert len(set(counts)) == 1


def test_egl_backend_draws_the_same_geometry():
    """The GPU path (here Mesa's software EGL when present) gives the same masks as TinyRenderer."""
    import pytest
    from helpers import straight_road

    from renderers import RendererUnavailable, make_renderer

    try:
        egl = make_renderer("egl", straight_road(), RIG)
    except RendererUnavailable as exc:
        pytest.skip(str(exc))
    tiny = make_renderer("tiny", straight_road(), RIG)
    snap = snapshot([car(1, 20.0, 2.0, yaw=0.3), car(2, 35.0, -5.0, model=("truck", "box_truck", 8.5, 2.45, 3.3))])
    try:
        boxes = {}
        for name, r in (("egl", egl), ("tiny", tiny)):
            out = r.render(snap)
            objects = extract_ground_truth(out.camera, snap.ego, out.vehicles, instance_ids=out.instance_ids)
            boxes[name] = np.array([o.visible_box for o in sorted(objects, key=lambda o: o.track_id)])
            r_mean, g_mean, _ = out.rgb[out.instance_ids == 1].mean(axis=0)
            assert r_mean > 1.5 * g_mean  # the red paint is drawn red, not black
        assert boxes["egl"].shape == (2, 4) and np.abs(boxes["egl"] - boxes["tiny"]).max() <= 2.0
    finally:
        egl.close()
        tiny.close()


def test_parked_bodies_are_capped_and_removed_ids_never_mislabel(renderer):
    from renderers.pybullet_renderer import MAX_IDLE_VEHICLES
    from scenarios.vehicle_models import VEHICLE_MODELS

    models = [(m.category, m.name, m.length, m.width, m.height) for m in VEHICLE_MODELS]
    static = renderer.body_count
    counts = []
    for step in range(4 * len(models)):  # five vehicles of one model per frame, the model changing every frame
        ids = [5 * step + k for k in range(5)]
        out = renderer.render(
            snapshot(
                [car(i, 20.0 + 6 * k, 3.5 * (k - 2), model=models[step % len(models)]) for k, i in enumerate(ids)],
                tick=step,
            )
        )
        assert set(np.unique(out.instance_ids)) - {-1} == set(ids)
        counts.append(renderer.body_count - static)
    # at most 4 bodies per vehicle (paint, glass, tyres, cargo): drawn + parked vehicles
    assert max(counts) <= 4 * (5 + MAX_IDLE_VEHICLES)
    assert counts[-1] == counts[-1 - len(models)]  # steady state: no growth once every model has been seen
