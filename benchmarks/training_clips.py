"""Shared by the calibrations: every action of the ``full`` set recorded on training clips (seeds >= 10000)."""

from __future__ import annotations

import argparse

from flowdet_plugin.forecast.consumer import CONSUMER_FLOW
from flowdet_plugin.replays.recording import record_clip
from flowdet_plugin.selection.operating_point import operating_setup
from scenarios.catalogue import load_scenario

CLIPS = (("stop_and_go", 10003), ("cruise", 10002))  # never evaluated on (docs/design.md §3)
FPS = 15.0


def calibration_arguments(doc: str) -> argparse.Namespace:
    """``--out`` (default benchmarks/results) and ``--frames`` (per clip, default the whole scenario)."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--out", default="benchmarks/results")
    parser.add_argument("--frames", type=int, help="frames per clip (default: the whole scenario)")
    return parser.parse_args()


def record_training_clips(frames: int | None):
    """The ``full`` set at ``FPS`` (its selection and profile) and each training clip's recording and ground
    truth, with each box's image motion."""
    setup = operating_setup(FPS, actions="full")
    full, profile = setup.selection, setup.profile
    clips = [
        record_clip(
            load_scenario(n).with_overrides(camera={"fps": FPS}),
            s,
            frames,
            selection=full,
            c_th=0.5,
            motion_flow=CONSUMER_FLOW,
        )
        for n, s in CLIPS
    ]
    return full, profile, clips
