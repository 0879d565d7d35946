"""Which frames a run reads: a render of a scenario, a recorded clip, a video file or an image folder,
and what the run records of them."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from flowdet_plugin.sources.clip import SimulatedClip
from flowdet_plugin.sources.clip_folder import ClipFolder
from flowdet_plugin.sources.unlabelled import ImageFolder, VideoFile
from scenarios.compute import ComputeSpec
from scenarios.spec import ScenarioSpec


@dataclass(frozen=True, kw_only=True)
class FrameSourceInfo:
    """What a run needs to know of its frames: a name, the rate [frames/s], the size [px], the summary's
    ``scenario`` record, and whether they carry ground truth to score against."""

    name: str
    fps: float
    width: int
    height: int
    identity: dict
    scored: bool
    compute: ComputeSpec = ComputeSpec()  # the scenario's compute profile (steady without a scenario)

    @classmethod
    def of_spec(cls, spec: ScenarioSpec, seed: int) -> FrameSourceInfo:
        """A scenario's frames (rendered or recorded): they carry ground truth."""
        c = spec.camera
        return cls(
            name=spec.name,
            fps=c.fps,
            width=c.width,
            height=c.height,
            identity=spec.identity(seed),
            scored=True,
            compute=spec.compute,
        )


def open_frames(
    *,
    clip: str | None,
    video_file: str | None = None,
    images: str | None = None,
    scenario: Callable[[], ScenarioSpec],
    seed: int | None,
    frames: int | None,
    fps: float | None,
    render_process: bool,
):
    """The frames of the one source given (``clip``, ``video_file`` or ``images``; a render of
    ``scenario()`` when none is) and their ``FrameSourceInfo``. ``frames``: at most this many;
    ``fps`` [frames/s]: a video's or an image folder's rate where it stores none; ``render_process``:
    a render simulates in a second process."""
    if clip is not None:
        recorded = ClipFolder(Path(clip), frames=frames)
        return recorded, FrameSourceInfo.of_spec(recorded.spec, recorded.seed)
    if video_file is not None:
        source = VideoFile(Path(video_file), fps, frames)
    elif images is not None:
        source = ImageFolder(Path(images), fps, frames)
    else:
        spec = scenario()
        rendered = SimulatedClip(spec, seed=seed, frames=frames, render_process=render_process)
        return rendered, FrameSourceInfo.of_spec(spec, rendered.seed)
    info = FrameSourceInfo(
        name=source.name,
        fps=source.fps,
        width=source.width,
        height=source.height,
        identity=source.identity(),
        scored=False,
    )
    return source, info
