"""``flowdet dataset``: every scenario of a ``DatasetConfig`` rendered at every seed, each clip a folder of
frames, COCO and YOLO labels, and the clips merged into one COCO file and a YOLO ``dataset.yaml``."""

from __future__ import annotations

import json
from pathlib import Path

from flowdet_plugin.export.clip_writer import ClipWriter, write_frames
from flowdet_plugin.export.coco_merge import CocoMerge
from flowdet_plugin.sources.clip import SimulatedClip
from flowdet_plugin.training.config import DatasetConfig
from scenarios.spec import ScenarioSpec


def write_dataset(cfg: DatasetConfig, out: Path, *, specs: list[ScenarioSpec]) -> dict:
    """Render ``specs`` at ``cfg.seeds`` into ``out`` (folders ``<scenario>_s<seed>/``), then write
    ``annotations.coco.json`` and ``dataset.yaml``; the merged COCO dataset."""
    merge = CocoMerge()
    for spec in specs:
        for seed in cfg.seeds:
            name = f"{spec.name}_s{seed}"
            clip = SimulatedClip(spec, seed=seed, frames=cfg.frames, renderer=cfg.renderer)
            writer = ClipWriter(out / name, spec.camera.fps, f"flowdet {name}", preview=False, yolo=True)
            write_frames(writer, clip, total=clip.rendered_count, label=name)
            merge.add(name, writer.coco.to_dict())
    info = {"description": f"flowdet {cfg.split} dataset", "seeds": cfg.seeds, "scenarios": [s.name for s in specs]}
    merged = merge.to_dict(info)
    (out / "annotations.coco.json").write_text(json.dumps(merged))
    names = [c["name"] for c in merged["categories"]]
    (out / "dataset.yaml").write_text(
        f"# YOLO layout: <clip>/frames/*.png with <clip>/labels/*.txt\npath: .\nnames: {names}\n"
    )
    return merged
