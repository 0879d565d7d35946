"""One frame assembly for every source that renders (the catalogue clip and any highway-env env):
the renderer's output of a world state + its ground truth -> a ``Frame``."""

from __future__ import annotations

import numpy as np

from flowdet_plugin.types import Frame, GroundTruthObject, Regime, SimSnapshot
from renderers.ground_truth import IgnoreFloors, extract_ground_truth


def assemble_frame(
    out,
    snap: SimSnapshot,
    index: int,
    *,
    scenario: str,
    seed: int,
    rgb: np.ndarray | None = None,
    floors: IgnoreFloors | None = None,
    regime: Regime = Regime.TRANSITION,
    extras: dict | None = None,
    objects: list[GroundTruthObject] | None = None,
) -> Frame:
    """The Frame of state ``snap`` rendered as ``out``; ``rgb`` replaces the rendered image (sensor effects),
    ``objects`` the ground truth extracted from ``out`` (already done elsewhere)."""
    if objects is None:
        objects = extract_ground_truth(
            out.camera, snap.ego, out.vehicles, instance_ids=out.instance_ids, floors=floors or IgnoreFloors()
        )
    return Frame(
        index=index,
        t=snap.t,
        scenario=scenario,
        seed=seed,
        rgb=out.rgb if rgb is None else rgb,
        depth=out.depth,
        instance_ids=out.instance_ids,
        camera=out.camera,
        ego=snap.ego,
        objects=objects,
        regime=regime,
        extras=extras or {},
    )
