"""flowdet: flow-assisted real-time detection with Lyapunov switching, as a driving-simulator plugin.

``FlowDetPerception(env)`` wraps any highway-env environment; ``import flowdet_plugin.envs``
registers ``flowdet/<scenario>-v0`` for every catalogue scenario (``ScenarioEnv``), and
``gym.make("flowdet_plugin.envs:flowdet/<scenario>-v0")`` does both at once. Importing this
package imports nothing else (not gymnasium, torch or pybullet): ``renderers`` and ``scenarios``
use its shared records (``types.py``) without registering anything.
"""

from __future__ import annotations


def __getattr__(name: str):
    if name == "FlowDetPerception":
        from flowdet_plugin.envs.wrapper import FlowDetPerception

        return FlowDetPerception
    if name == "ScenarioEnv":
        from flowdet_plugin.envs.scenario_env import ScenarioEnv

        return ScenarioEnv
    if name == "register_envs":
        from flowdet_plugin.envs import register_envs

        return register_envs
    raise AttributeError(f"module 'flowdet_plugin' has no attribute {name!r}")


__all__ = ["FlowDetPerception", "ScenarioEnv", "register_envs"]
