"""Every action of a selection on every frame of a clip, with the clip's COCO ground truth."""

from __future__ import annotations

from flowdet_plugin.perception.recording import record_outcomes
from flowdet_plugin.scoring.coco_format import CocoBuilder
from flowdet_plugin.selection.config import SelectionConfig
from flowdet_plugin.selection.replay import FrameOutcomes
from flowdet_plugin.sources.clip import SimulatedClip
from scenarios.spec import ScenarioSpec


def _adding_to(coco: CocoBuilder, frames):
    """The frames, each added to ``coco`` (its ground truth, with its time) as it passes."""
    for frame in frames:
        coco.add(frame, f"{frame.index:06d}")
        yield frame


def record_clip(
    spec: ScenarioSpec,
    seed: int | None,
    frames: int | None,
    *,
    selection: SelectionConfig,
    c_th: float,
    motion_flow: str | None = None,
    render_process: bool = False,
) -> tuple[list[FrameOutcomes], dict]:
    """Every action of ``selection`` on every frame of the clip (with each box's image motion when
    ``motion_flow`` names a flow estimator), and the clip's COCO ground truth (with times).
    ``render_process``: the clip's world in a second process (``SimulatedClip``)."""
    clip = SimulatedClip(spec, seed=seed, frames=frames, render_process=render_process)
    return record_frames(clip, f"flowdet {spec.name} seed {clip.seed}", selection, c_th=c_th, motion_flow=motion_flow)


def record_frames(
    frames, description: str, selection: SelectionConfig, *, c_th: float, motion_flow: str | None = None
) -> tuple[list[FrameOutcomes], dict]:
    """``record_clip`` on any source of labelled frames (``rendered_count`` of them): a render or a recorded clip."""
    coco = CocoBuilder(description)
    recorded = record_outcomes(
        _adding_to(coco, frames), selection, c_th, total=frames.rendered_count, motion_flow=motion_flow
    )
    return recorded, coco.to_dict()
