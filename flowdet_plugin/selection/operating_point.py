"""The operating point: how heavily each action loads the compute queue at the camera's frame rate.

An action's queue load is a / b: the frames that arrive during one of its cycles (a = fps x cycle
time, Eq. 8) over the frames it serves (b, Eq. 7). Above 1 the backlog grows while it runs, below
1 it drains. Switching has something to trade only when one action keeps up and another does not.

The emulated platform is a multiple of the calibrated latency profile (``platform_scale``). Its
default follows the camera: it holds ODN's load at the value the catalogue's 15 fps cameras have
at scale 24 (0.896), i.e. scale = 24 x 15 / fps, so a 10, 20 or 30 fps scenario shows the same
trade-off instead of a queue that never fills or never drains. A given ``platform_scale`` wins.
Loads are taken at zero candidates (the calibrated base cost; candidates add < 1%).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from flowdet_plugin.selection.action_sets import action_set
from flowdet_plugin.selection.config import (
    DEFAULT_PLATFORM_SCALE,
    DEFAULT_RUN_V,
    Action,
    SelectionConfig,
    camera_selection,
)
from flowdet_plugin.selection.latency import DEFAULT_PROFILE, LatencyProfile, scaled_profile, with_cost_ratios

REFERENCE_FPS = 15.0  # [frames/s] the camera rate at which DEFAULT_PLATFORM_SCALE was chosen

Platform = Literal["measured-here", "paper-cpu", "paper-gpu"]
PLATFORMS: dict[str, LatencyProfile] = {
    "measured-here": DEFAULT_PROFILE,  # benchmarks/bench_latency_profile.py on this 2-core CPU
    "paper-cpu": LatencyProfile(base_ms={"odn": 67.0, "hybrid": 133.0}),  # the paper's CPU (Table 4)
    "paper-gpu": LatencyProfile(base_ms={"odn": 55.0, "hybrid": 83.0}),  # the paper's GPU (Table 4)
}


class OperatingPoint(BaseModel):
    """The emulated platform and each action's queue load a/b at the camera's rate."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)
    fps: float = Field(gt=0.0, description="camera frames per second")
    platform: Platform = Field(
        "measured-here", description="the latency profile: measured-here, paper-cpu or paper-gpu"
    )
    platform_scale: float = Field(gt=0.0)
    source: str = Field(
        description="'camera' (the default scale, follows fps), 'given' or 'platform' (a named one as it is)"
    )
    loads: dict[str, float] = Field(description="a/b per action name at zero candidates")
    warning: str | None = None


def in_force(point: OperatingPoint, *, V: float | str, width: int, height: int, frames: int, compute: str) -> dict:
    """The settings a run used, defaults resolved (the report's settings table shows these where the
    config left a field to its default): V (a number, or a line when each rule keeps its own), the
    platform scale, the camera size [px] and rate [frames/s], the frames run and the compute profile."""
    return {
        "V": V,
        "platform_scale": round(point.platform_scale, 4),
        "size": f"{width}x{height}",
        "fps": point.fps,
        "frames": frames,
        "compute": compute,
    }


def camera_platform_scale(fps: float) -> float:
    """The default platform scale at ``fps`` [frames/s]: ODN's load as at 15 fps with scale 24."""
    return DEFAULT_PLATFORM_SCALE * REFERENCE_FPS / fps


def queue_loads(selection: SelectionConfig, profile: LatencyProfile) -> dict[str, float]:
    """a/b of every action: w_fps x cycle [s] / service."""
    return {a.name: round(selection.weights.w_fps * profile.cycle_s(a.name) / a.service, 4) for a in selection.actions}


def load_warning(loads: dict[str, float]) -> str | None:
    """A plain sentence when no action keeps up, or every action does; None when there is a trade-off."""
    shown = ", ".join(f"{k} {v:.2f}" for k, v in loads.items())
    if min(loads.values()) >= 1.0:
        return (
            f"no action keeps up (queue load a/b: {shown}): the backlog grows under every policy; "
            "lower --platform-scale or the camera fps"
        )
    if len(loads) > 1 and max(loads.values()) < 1.0:
        return (
            f"every action keeps up (queue load a/b: {shown}): the queue never fills, so switching has "
            "nothing to trade; raise --platform-scale"
        )
    return None


@dataclass(frozen=True)
class OperatingSetup:
    """What a run is set up with: the action set and its weights (``selection``), the latency profile
    (``profile``) and the operating point they give (``point``: the platform and each action's load)."""

    selection: SelectionConfig
    profile: LatencyProfile
    point: OperatingPoint


def operating_setup(
    fps: float,
    *,
    V: float = DEFAULT_RUN_V,
    platform_scale: float | None = None,
    platform: Platform = "measured-here",
    actions: str | Sequence[Action] = "paper",
    cost_ratios: dict[str, float] | None = None,
) -> OperatingSetup:
    """An action set (its name in ``action_sets.py``, default the paper's pair, or the actions themselves) at
    camera rate ``fps``, its latency profile, and the loads they give.

    ``platform``: ``measured-here`` (the calibrated profile of this machine, scaled to follow the
    camera unless ``platform_scale`` is given) or one of the paper's platforms (``paper-cpu``: ODN
    67 ms, Hybrid 133 ms; ``paper-gpu``: 55 / 83 ms), taken as they are (scale 1 unless given).
    ``cost_ratios``: per action, its cycle with a user's detector over its cycle with ours (timed on this
    machine); the platform's cost of that action is multiplied by it.
    """
    if platform not in PLATFORMS:
        raise ValueError(f"platform: expected one of {', '.join(PLATFORMS)}, got {platform!r}")
    follows_camera = platform == "measured-here" and platform_scale is None
    scale = camera_platform_scale(fps) if follows_camera else 1.0 if platform_scale is None else platform_scale
    selection = camera_selection(fps, V, action_set(actions) if isinstance(actions, str) else list(actions))
    base = PLATFORMS[platform]
    ratios = {name: r for name, r in (cost_ratios or {}).items() if name in base.base_ms}  # the rest: missing below
    profile = scaled_profile(scale, with_cost_ratios(base, ratios))
    missing = [a.name for a in selection.actions if a.name not in profile.base_ms]
    if missing:
        raise ValueError(
            f"actions: platform {platform} has costs for {', '.join(profile.base_ms)} only, not for "
            f"{', '.join(missing)}; use --platform measured-here or --actions paper"
        )
    source = "camera" if follows_camera else "given" if platform_scale is not None else "platform"
    return OperatingSetup(selection, profile, point_of(selection, profile, source, platform=platform))


def point_of(
    selection: SelectionConfig, profile: LatencyProfile, source: str = "given", *, platform: Platform = "measured-here"
) -> OperatingPoint:
    """The operating point of a selection (its w_fps is the camera rate) on ``profile``."""
    loads = queue_loads(selection, profile)
    return OperatingPoint(
        fps=selection.weights.w_fps,
        platform=platform,
        platform_scale=round(profile.platform_scale, 6),
        source=source,
        loads=loads,
        warning=load_warning(loads),
    )


def describe(point: OperatingPoint) -> str:
    """One line for the terminal."""
    loads = ", ".join(f"{k} {v:.2f}" for k, v in point.loads.items())
    scale = f"platform {point.platform} x {point.platform_scale:g} ({point.source})"
    return f"Operating point: {point.fps:g} fps, {scale}; queue load a/b: {loads}"


def announce(point: OperatingPoint) -> None:
    """The operating point on stderr, and its warning when there is one (before a long run starts)."""
    print(f"flowdet: {describe(point)}", file=sys.stderr)
    if point.warning:
        print(f"flowdet: warning: {point.warning}", file=sys.stderr)
