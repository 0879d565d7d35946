"""Gymnasium ids for the catalogue scenarios: ``flowdet/<name>-v0`` -> ``scenario_env.ScenarioEnv``.

Registered on ``import flowdet_plugin.envs`` (only gymnasium and the catalogue's file names are
loaded then); ``gym.make("flowdet_plugin.envs:flowdet/stop_and_go-v0")`` imports it on the fly.

- ``scenario_env``: ``ScenarioEnv``, a catalogue scenario with flowdet's perception on every step;
- ``wrapper``: ``FlowDetPerception(env)``, the same perception on any highway-env environment.
"""

from __future__ import annotations

import gymnasium as gym

from scenarios.catalogue import catalogue_names


def env_id(scenario: str) -> str:
    """The gymnasium id of a catalogue scenario."""
    return f"flowdet/{scenario}-v0"


def register_envs() -> list[str]:
    """Register every catalogue scenario (idempotent); the ids."""
    ids = []
    for name in catalogue_names():
        ids.append(env_id(name))
        if ids[-1] not in gym.registry:
            gym.register(
                id=ids[-1], entry_point="flowdet_plugin.envs.scenario_env:ScenarioEnv", kwargs={"scenario": name}
            )
    return ids


register_envs()
