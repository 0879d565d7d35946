"""flowdet: flow-assisted real-time detection with Lyapunov switching, as a driving-simulator plugin.

``FlowDetPerception(env)`` wraps any highway-env environment (imported lazily: torch and pybullet
load only when it is used).
"""

from __future__ import annotations


def __getattr__(name: str):
    if name == "FlowDetPerception":
        from flowdet_plugin.wrapper import FlowDetPerception

        return FlowDetPerception
    raise AttributeError(f"module 'flowdet_plugin' has no attribute {name!r}")


__all__ = ["FlowDetPerception"]
