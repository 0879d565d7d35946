"""flowdet inside gymnasium: the wrapper around a plain highway-env env, and the catalogue's env ids."""

from __future__ import annotations

import pytest


def test_wrapper_around_a_plain_highway_env_passes_check_env_and_reports_perception():
    import warnings

    import gymnasium as gym
    import highway_env  # noqa: F401
    from gymnasium.utils.env_checker import check_env

    from flowdet_plugin import FlowDetPerception
    from renderers import CameraRig

    env = gym.make(
        "highway-v0",
        render_mode=None,
        config={"policy_frequency": 15, "simulation_frequency": 15, "vehicles_count": 10},
    )
    wrapped = FlowDetPerception(
        env,
        rig=CameraRig(width=320, height=192, hfov_deg=70.0, mount=(1.0, 0.0, 1.4), pitch_deg=2.0, near=0.3, far=250.0),
        image_observation=True,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # highway-env's own observation-bound warnings
        check_env(wrapped, skip_render_check=True)
    obs, info = wrapped.reset(seed=5)
    assert obs["image"].shape == (192, 320, 3) and info["flowdet"]["decision"]["frame"] == 0
    assert info["flowdet_operating_point"]["fps"] == 15.0  # one key for it, in both envs
    obs, _, _, _, info = wrapped.step(1)
    fd = info["flowdet"]
    assert fd["decision"]["frame"] == 1 and fd["frame"]["index"] == 1
    assert fd["decision"]["action"] in ("odn", "hybrid") and fd["scores"]["objects"] == sum(
        1 for o in fd["frame"]["objects"] if o["visible_box"] is not None and not o["ignore"]
    )
    wrapped.close()
    with pytest.raises(ValueError, match="expected a highway-env environment"):
        FlowDetPerception(gym.make("CartPole-v1"))


@pytest.mark.slow
def test_catalogue_scenarios_are_gymnasium_envs_with_perception_in_the_loop():
    import warnings

    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import flowdet_plugin

    ids = flowdet_plugin.register_envs()
    assert "flowdet/stop_and_go-v0" in ids and all(i in gym.registry for i in ids)
    env = gym.make("flowdet/stop_and_go-v0", frames=4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the checker's advice on non-normalised Box actions
        check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=4)
    assert obs.shape == (384, 640, 3) and info["flowdet"]["frame"]["index"] == 0
    assert info["flowdet_operating_point"] == info["operating_point"]  # the old key, for one more release
    steps, truncated = 0, False
    while not truncated:
        obs, reward, terminated, truncated, info = env.step([info["profile_speed"]])
        steps += 1
        assert not terminated and 0.0 <= reward <= 1.0
    assert steps == 3 and info["flowdet"]["decision"]["frame"] == 3
    from scenarios.simulation import EgoControl

    with pytest.raises(ValueError, match="ego control: expected a finite value"):
        env.unwrapped._world.world.sim.step(EgoControl(acceleration=float("nan")))
    env.close()
