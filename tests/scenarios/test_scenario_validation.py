"""Every bound and validator of the scenario schema, hit on both sides, and the documented defaults."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from scenarios import spec as S

SEG = {"speed": 10.0, "duration": 1.0}
REQUIRED = {
    S.SpeedSegment: SEG,
    S.ScaleSegment: {"scale": 1.0, "duration": 1.0},
    S.EgoSpec: {"profile": [SEG]},
    S.LeadSpec: {"profile": [SEG]},
    S.LaneChangeSpec: {"to_lane": 1, "at_s": 0.0},
}

# (model, field, accepted values, rejected values): each bound exactly at its limit and just past it
BOUNDS = [
    (S.RoadSpec, "lanes_count", [1, 8], [0, 9]),
    (S.RoadSpec, "vehicles_count", [0, 400], [-1, 401]),
    (S.RoadSpec, "vehicles_density", [1e-6, 10.0], [0.0, 10.01]),
    (S.SpeedSegment, "speed", [0.0, 40.0], [-0.01, 40.01]),
    (S.SpeedSegment, "duration", [1e-6], [0.0]),
    (S.ScaleSegment, "scale", [0.0, 2.0], [-0.01, 2.01]),
    (S.ScaleSegment, "duration", [1e-6], [0.0]),
    (S.TrafficSpec, "ego_lane_clear_ahead", [0.0], [-0.1]),
    (S.TrafficSpec, "window_behind", [1e-6], [0.0]),
    (S.TrafficSpec, "window_ahead", [1e-6], [0.0]),
    (S.TrafficSpec, "speed_range", [(0.0, 0.0), (0.0, 40.0), (40.0, 40.0)], [(-0.1, 5.0), (6.0, 5.0), (5.0, 40.1)]),
    (
        S.TrafficSpec,
        "class_mix",
        [{"car": 0.0, "bus": 1.0}, {"truck": 0.2}],
        [{}, {"car": -0.5, "truck": 2.0}, {"car": 0.0}],
    ),
    (S.EgoSpec, "initial_speed", [0.0, 40.0], [-0.01, 40.01]),
    (S.EgoSpec, "max_acceleration", [1e-6, 10.0], [0.0, 10.01]),
    (S.EgoSpec, "max_deceleration", [1e-6, 10.0], [0.0, 10.01]),
    (S.EgoSpec, "lane_id", [0, None], [-1]),
    (S.EgoSpec, "profile", [[SEG]], [[]]),
    (S.CameraSpec, "fps", [1e-3, 120.0], [0.0, 120.01]),
    (S.CameraSpec, "width", [1, 4096], [0, 4097]),
    (S.CameraSpec, "height", [1, 4096], [0, 4097]),
    (S.CameraSpec, "hfov_deg", [1.01, 169.9], [1.0, 170.0]),
    (S.CameraSpec, "pitch_deg", [-30.0, 45.0], [-30.01, 45.01]),
    (S.CameraSpec, "near", [1e-3], [0.0]),
    (S.CameraSpec, "far", [0.31, 1e4], [0.0, 0.3]),  # must exceed near (0.3)
    (S.ExposureSpec, "base", [1e-6, 4.0], [0.0, 4.01]),
    (S.ExposureSpec, "amplitude", [0.0, 0.999], [-0.01, 1.0]),
    (S.ExposureSpec, "period", [1e-6], [0.0]),
    (S.LightingSpec, "sun_elevation_deg", [0.0, 90.0], [-0.01, 90.01]),
    (S.LightingSpec, "ambient", [0.0, 1.0], [-0.01, 1.01]),
    (S.LightingSpec, "diffuse", [0.0, 1.0], [-0.01, 1.01]),
    (S.LightingSpec, "specular", [0.0, 1.0], [-0.01, 1.01]),
    (S.SensorSpec, "noise_sigma", [0.0, 64.0], [-0.01, 64.01]),
    (S.SensorSpec, "motion_blur_shutter", [0.0, 1.0], [-0.01, 1.01]),
    (S.SensorSpec, "motion_blur_samples", [2, 32], [1, 33]),
    (S.GroundTruthSpec, "min_box_height_px", [0.0], [-0.1]),
    (S.GroundTruthSpec, "min_visible_fraction", [0.0, 1.0], [-0.01, 1.01]),
    (S.LeadSpec, "gap", [2.01, 200.0], [2.0, 200.01]),
    (S.LeadSpec, "initial_speed", [0.0, 40.0], [-0.01, 40.01]),
    (S.LeadSpec, "max_acceleration", [1e-6, 10.0], [0.0, 10.01]),
    (S.LeadSpec, "max_deceleration", [1e-6, 10.0], [0.0, 10.01]),
    (S.LeadSpec, "lane", [-7, 7], [-8, 8]),
    (S.LaneChangeSpec, "to_lane", [-7, 7], [-8, 8]),
    (S.LaneChangeSpec, "at_s", [0.0], [-0.01]),
    (S.LaneChangeSpec, "ego_ttc_s", [0.0], [-0.01]),
    (S.LaneChangeSpec, "ahead_ttc_s", [1e-6], [0.0]),
    (S.CriteriaSpec, "min_ttc_s", [1e-6, None], [0.0]),
    (S.CriteriaSpec, "min_headway_s", [1e-6, None], [0.0]),
    (S.CriteriaSpec, "min_gap_m", [1e-6, None], [0.0]),
    (S.CriteriaSpec, "max_queue_mean", [1e-6, None], [0.0]),
    (S.CriteriaSpec, "max_queue_max", [1e-6, None], [0.0]),
]


@pytest.mark.parametrize("model, field, good, bad", BOUNDS, ids=[f"{m.__name__}.{f}" for m, f, _, _ in BOUNDS])
def test_every_bound_accepts_its_limit_and_rejects_past_it(model, field, good, bad):
    base = REQUIRED.get(model, {})
    for value in good:
        model.model_validate({**base, field: value})  # accepted
    for value in bad:
        with pytest.raises(ValidationError) as err:
            model.model_validate({**base, field: value})
        assert field in str(err.value)


def test_documented_defaults():
    assert (S.RoadSpec().lanes_count, S.RoadSpec().vehicles_count, S.RoadSpec().vehicles_density) == (4, 30, 1.0)
    t = S.TrafficSpec()
    assert (
        t.speed_range,
        t.class_mix,
        t.speed_profile,
        t.recycle,
        t.ego_lane_clear_ahead,
        t.window_behind,
        t.window_ahead,
    ) == ((20.0, 26.0), {"car": 0.8, "truck": 0.15, "bus": 0.05}, (), True, 0.0, 100.0, 300.0)
    e = S.EgoSpec(profile=[SEG])
    assert (e.initial_speed, e.max_acceleration, e.max_deceleration, e.lane_id, e.loop) == (20.0, 3.0, 4.0, None, True)
    c = S.CameraSpec()
    assert (c.fps, c.width, c.height, c.hfov_deg, c.mount, c.pitch_deg, c.near, c.far) == (
        15.0,
        640,
        384,
        70.0,
        (1.0, 0.0, 1.4),
        2.0,
        0.3,
        250.0,
    )
    assert (S.ExposureSpec().base, S.ExposureSpec().amplitude, S.ExposureSpec().period) == (1.0, 0.0, 10.0)
    lt = S.LightingSpec()
    assert (lt.sun_azimuth_deg, lt.sun_elevation_deg, lt.ambient, lt.diffuse, lt.specular) == (
        40.0,
        50.0,
        0.6,
        0.5,
        0.05,
    )
    s = S.SensorSpec()
    assert (s.noise_sigma, s.motion_blur_shutter, s.motion_blur_samples) == (0.0, 0.0, 5)
    assert (S.GroundTruthSpec().min_box_height_px, S.GroundTruthSpec().min_visible_fraction) == (6.0, 0.1)
    lead = S.LeadSpec(profile=[SEG])
    assert (lead.gap, lead.initial_speed, lead.max_acceleration, lead.max_deceleration, lead.category, lead.loop) == (
        40.0,
        20.0,
        2.0,
        6.0,
        "car",
        False,
    )
    k = S.CriteriaSpec()
    assert (
        k.no_collision,
        k.min_ttc_s,
        k.min_headway_s,
        k.min_gap_m,
        k.max_queue_mean,
        k.max_queue_max,
        k.min_recall,
    ) == (True, 1.5, None, None, None, None, {})
    sc = S.ScenarioSpec(name="x", ego={"profile": [SEG]})
    assert (sc.env_id, sc.duration, sc.seed, sc.lead, sc.criteria, sc.description) == (
        "highway-v0",
        30.0,
        0,
        None,
        None,
        "",
    )


def _scenario(**fields) -> dict:
    return {"name": "x", "ego": {"profile": [SEG]}, **fields}


def test_scenario_level_rules_on_both_sides():
    with pytest.raises(ValidationError, match="traffic.recycle is only supported on highway-v0"):
        S.ScenarioSpec.model_validate(_scenario(env_id="merge-v0"))
    assert S.ScenarioSpec.model_validate(_scenario(env_id="merge-v0", traffic={"recycle": False})).env_id == "merge-v0"
    lead = {"gap": 40.0, "profile": [SEG]}
    with pytest.raises(ValidationError, match=r"lead is only supported on highway-v0 \(env_id is roundabout-v1\)"):
        S.ScenarioSpec.model_validate(
            _scenario(env_id="roundabout-v1", traffic={"recycle": False, "ego_lane_clear_ahead": 100.0}, lead=lead)
        )
    with pytest.raises(ValidationError, match=r"must exceed lead.gap \+ 20 m"):
        S.ScenarioSpec.model_validate(_scenario(traffic={"ego_lane_clear_ahead": 59.9}, lead=lead))
    assert (
        S.ScenarioSpec.model_validate(_scenario(traffic={"ego_lane_clear_ahead": 60.0}, lead=lead)).lead.gap == 40.0
    )  # exactly gap + 20
    with pytest.raises(
        ValidationError, match=r"ego.lane_id \(5\) must be below road.lanes_count \(2\): lanes are 0..1"
    ):
        S.ScenarioSpec.model_validate(_scenario(road={"lanes_count": 2}, ego={"profile": [SEG], "lane_id": 5}))
    assert S.ScenarioSpec.model_validate(_scenario(road={"lanes_count": 2}, ego={"profile": [SEG], "lane_id": 1}))
    for bad in ({"duration": 0.0}, {"seed": -1}, {"name": ""}):
        with pytest.raises(ValidationError):
            S.ScenarioSpec.model_validate(_scenario(**bad))


def test_frame_count_and_overrides():
    spec = S.ScenarioSpec.model_validate(_scenario(duration=2.0, camera={"fps": 15.0}))
    assert spec.frame_count == 30
    assert S.ScenarioSpec.model_validate(_scenario(duration=0.01)).frame_count == 1  # never zero frames
    assert (
        S.ScenarioSpec.model_validate(_scenario(duration=0.1, camera={"fps": 25.0})).frame_count == 2
    )  # round(2.5) = 2
    moved = spec.with_overrides(camera={"width": 320}, duration=4.0)
    assert (moved.camera.width, moved.camera.height, moved.camera.fps, moved.duration, moved.frame_count) == (
        320,
        384,
        15.0,
        4.0,
        60,
    )
    with pytest.raises(ValidationError):
        spec.with_overrides(camera={"width": 0})


@pytest.mark.parametrize(
    "model, field, value",
    [
        (S.CameraSpec, "far", float("inf")),
        (S.CameraSpec, "mount", (float("nan"), 0.0, 1.4)),
        (S.RoadSpec, "vehicles_density", float("nan")),
        (S.LightingSpec, "sun_azimuth_deg", float("inf")),
    ],
)
def test_non_finite_numbers_are_rejected_and_specs_are_frozen(model, field, value):
    with pytest.raises(ValidationError, match="finite number"):
        model.model_validate({field: value})
    with pytest.raises(ValidationError):
        S.CameraSpec().fps = 10.0


def test_frames_too_small_for_the_flow_are_refused_where_sizes_are_given(capsys):
    from flowdet_plugin.cli import main
    from flowdet_plugin.sources.clip import SimulatedClip
    from scenarios.catalogue import load_scenario

    spec = load_scenario("stop_and_go")
    for width, height in ((15, 23), (23, 15), (23, 23)):
        small = spec.with_overrides(camera={"width": width, "height": height})
        assert SimulatedClip(small, frames=1).spec.camera.width == width
    for width, height in ((22, 22), (16, 16), (14, 40), (40, 14)):
        small = spec.with_overrides(camera={"width": width, "height": height})
        message = rf"scenario stop_and_go: camera.width x camera.height: {width}x{height} px is too small"
        with pytest.raises(ValueError, match=message):
            SimulatedClip(small, frames=1)
    assert main(["run", "stop_and_go", "--size", "16x16", "--frames", "2"]) == 2
    assert "flowdet: error: --size: 16x16 px is too small: frames need 15 px a side" in capsys.readouterr().err


def test_a_spec_file_that_is_not_utf8_is_named(tmp_path):
    from flowdet_plugin.sweep.spec import SweepSpecError, load_sweep_spec
    from scenarios.catalogue import ScenarioError, load_scenario

    latin1 = tmp_path / "latin1.yaml"
    latin1.write_bytes("name: café\nego: {profile: [{speed: 1, duration: 1}]}\n".encode("latin-1"))
    with pytest.raises(ScenarioError, match=rf"^scenario {latin1}: not UTF-8 text \(byte 9"):
        load_scenario(latin1)
    with pytest.raises(SweepSpecError, match=rf"^sweep spec {latin1}: not UTF-8 text \(byte 9"):
        load_sweep_spec(latin1)


def test_a_lane_change_needs_one_trigger_and_the_criteria_must_check_something():
    for trigger in ({"at_s": 0.0}, {"ego_ttc_s": 2.0}, {"ahead_ttc_s": 1.5}):
        assert S.LaneChangeSpec.model_validate({"to_lane": -1, **trigger}).to_lane == -1
    with pytest.raises(ValidationError, match="lane_change needs a trigger: at_s, ego_ttc_s or ahead_ttc_s"):
        S.LaneChangeSpec.model_validate({"to_lane": 1})
    with pytest.raises(ValidationError, match="criteria check nothing"):
        S.CriteriaSpec.model_validate({"no_collision": False, "min_ttc_s": None})  # min_ttc_s 1.5 by default
    assert S.CriteriaSpec.model_validate({"no_collision": False, "min_ttc_s": None, "min_gap_m": 2.0}).min_gap_m == 2.0


def test_a_scripted_vehicle_beside_the_ego_needs_the_egos_lane():
    beside = {"gap": 40.0, "lane": 1, "profile": [SEG]}
    clear = {"ego_lane_clear_ahead": 60.0}
    with pytest.raises(ValidationError, match=r"lead: a vehicle outside the ego's lane needs ego.lane_id"):
        S.ScenarioSpec.model_validate(_scenario(traffic=clear, lead=beside))
    changing = {"gap": 40.0, "profile": [SEG], "lane_change": {"to_lane": 1, "at_s": 1.0}}
    with pytest.raises(ValidationError, match="needs ego.lane_id"):
        S.ScenarioSpec.model_validate(_scenario(traffic=clear, lead=changing))
    ego = {"profile": [SEG], "lane_id": 0}
    spec = S.ScenarioSpec.model_validate(_scenario(traffic=clear, lead=beside, ego=ego, road={"lanes_count": 3}))
    assert spec.lead.lane == 1 and spec.ego.lane_id == 0
    with pytest.raises(ValidationError, match=r"lane offset -1 from ego.lane_id 0 is off the road \(lanes 0..2\)"):
        S.ScenarioSpec.model_validate(
            _scenario(traffic=clear, lead={**beside, "lane": -1}, ego=ego, road={"lanes_count": 3})
        )


def test_a_specs_identity_and_an_override_of_a_section_it_lacks():
    spec = S.ScenarioSpec.model_validate(_scenario(seed=7, camera={"width": 320, "height": 192, "fps": 20.0}))
    assert spec.identity(None) == {"name": "x", "seed": 7, "camera": "320x192", "fps": 20.0}
    assert spec.identity(3)["seed"] == 3
    assert spec.lead is None
    led = spec.with_overrides(lead={"gap": 40.0, "profile": [SEG]}, traffic={"ego_lane_clear_ahead": 60.0})
    assert led.lead.gap == 40.0 and led.traffic.ego_lane_clear_ahead == 60.0 and led.traffic.recycle is True
    assert led.with_overrides(lead=None).lead is None  # a section replaced by None, not merged
