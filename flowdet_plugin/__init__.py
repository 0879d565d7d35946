"""flowdet: flow-assisted real-time detection with Lyapunov switching, as a driving-simulator plugin.

``FlowDetPerception(env)`` wraps any highway-env environment; ``gym.make("flowdet/<scenario>-v0")``
runs a catalogue scenario with the perception in the loop (``ScenarioEnv``). Both import lazily:
torch and pybullet load only when one is used.
"""

from __future__ import annotations

from flowdet_plugin.envs import register_envs

register_envs()


def __getattr__(name: str):
    if name == "FlowDetPerception":
        from flowdet_plugin.wrapper import FlowDetPerception

        return FlowDetPerception
    if name == "ScenarioEnv":
        from flowdet_plugin.scenario_env import ScenarioEnv

        return ScenarioEnv
    raise AttributeError(f"module 'flowdet_plugin' has no attribute {name!r}")


__all__ = ["FlowDetPerception", "ScenarioEnv", "register_envs"]
