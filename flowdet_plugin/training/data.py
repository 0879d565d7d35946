"""Detector training data rendered from the scenario catalogue on training seeds (>= 10000).

Two kinds of clip: each (catalogue scenario, seed) and each approach scene
(``training/approach.py``: a stopped or slow vehicle closed on from 120-190 m). Every clip gets its
own seeded lighting, exposure and sensor-noise variation, is rendered with every ``frame_step``-th
frame kept and stored at ``image_size`` (the camera size; training warps each view to the network
input). Clips are rendered in parallel worker processes and cached (images as one ``.npy``, labels
as JSON) keyed by the build parameters and every scene's content, so a resumed run does not render again.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import os
import time
import zlib
from dataclasses import asdict, dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from flowdet_plugin.common.progress import progress
from flowdet_plugin.detectors.model import resize_to_input
from flowdet_plugin.export.staging import resumable_output_dir
from flowdet_plugin.scoring.coco_format import CATEGORIES
from flowdet_plugin.sources.clip import SimulatedClip
from flowdet_plugin.training.approach import approach_spec, approach_ticks
from flowdet_plugin.types import Frame
from scenarios.catalogue import load_scenario
from scenarios.seeds import TRAIN_SEED_MIN
from scenarios.spec import ScenarioSpec


@dataclass(frozen=True, kw_only=True)
class DataPlan:
    """Which clips to render: catalogue ``scenarios`` x ``seeds``, ``frames`` ticks each, one kept per
    ``frame_step``; plus one approach scene per ``approach_seeds`` entry, one frame kept per
    ``approach_frame_step``. Images are stored at ``image_size`` (w, h) [px]."""

    scenarios: tuple[str, ...]
    seeds: tuple[int, ...]
    frames: int
    frame_step: int
    image_size: tuple[int, int]
    approach_seeds: tuple[int, ...]
    approach_frame_step: int

    def __post_init__(self) -> None:
        seeds = (*self.seeds, *self.approach_seeds)
        if not self.seeds or min(seeds) < TRAIN_SEED_MIN:
            raise ValueError(
                f"seeds: detector training uses seeds >= {TRAIN_SEED_MIN} (docs/design.md §3), got {sorted(seeds)[:3]}"
            )

    @property
    def key(self) -> str:
        """A hash of the plan and of each clip's scene: editing a scenario renders its data again."""
        content = {**asdict(self), "specs": [job[0].model_dump(mode="json") for job in self.jobs]}
        return hashlib.sha1(json.dumps(content, sort_keys=True).encode()).hexdigest()[:12]

    @cached_property
    def jobs(self) -> list[tuple[ScenarioSpec, int, int, int, tuple[int, int]]]:
        """(varied scene, seed, ticks, frame step, image size) of every clip, catalogue clips first
        (built once: ``key`` hashes them and rendering runs them)."""
        jobs = [
            (varied_spec(load_scenario(name), seed), seed, self.frames, self.frame_step, self.image_size)
            for name in self.scenarios
            for seed in self.seeds
        ]
        for seed in self.approach_seeds:
            spec = varied_spec(approach_spec(seed), seed)
            jobs.append((spec, seed, approach_ticks(spec, self.frames), self.approach_frame_step, self.image_size))
        return jobs


def varied_spec(spec: ScenarioSpec, seed: int) -> ScenarioSpec:
    """``spec`` with lighting / exposure / noise variation (the appearance domain to cover), seeded by
    ``seed`` and the scene's name."""
    rng = np.random.default_rng([seed, 77, zlib.crc32(spec.name.encode())])
    return spec.with_overrides(
        sensor={
            "noise_sigma": float(rng.uniform(0.0, 4.0)),
            "motion_blur_shutter": float(rng.uniform(0.0, 0.5)),
            "exposure": {
                "base": float(rng.uniform(0.75, 1.25)),
                "amplitude": float(rng.uniform(0.0, 0.12)),
                "period": float(rng.uniform(6.0, 20.0)),
            },
            "lighting": {
                "sun_azimuth_deg": float(rng.uniform(0.0, 360.0)),
                "sun_elevation_deg": float(rng.uniform(15.0, 80.0)),
                "ambient": float(rng.uniform(0.4, 0.8)),
                "diffuse": float(rng.uniform(0.3, 0.7)),
                "specular": float(rng.uniform(0.0, 0.15)),
            },
        }
    )


def frame_labels(frame: Frame, scale: tuple[float, float]) -> dict:
    """Visible boxes of a frame scaled to the stored image.

    ``boxes`` [[class, x0, y0, x1, y1]], ``ignore`` [[x0, y0, x1, y1]] [px].
    """
    sx, sy = scale
    boxes, ignore = [], []
    for obj in frame.objects:
        if obj.visible_box is None:
            continue
        x0, y0, x1, y1 = obj.visible_box
        box = [round(x0 * sx, 2), round(y0 * sy, 2), round(x1 * sx, 2), round(y1 * sy, 2)]
        (ignore if obj.ignore else boxes).append(box if obj.ignore else [CATEGORIES.index(obj.category), *box])
    return {
        "scenario": frame.scenario,
        "seed": frame.seed,
        "index": frame.index,
        "regime": frame.regime.value,
        "boxes": boxes,
        "ignore": ignore,
    }


def _render_clip(job: tuple[ScenarioSpec, int, int, int, tuple[int, int]]) -> tuple[np.ndarray, list[dict]]:
    spec, seed, frames, frame_step, image_size = job
    clip = SimulatedClip(spec, seed=seed, frames=frames, frame_step=frame_step)
    images, labels = [], []
    for frame in clip:
        scale = (image_size[0] / frame.camera.width, image_size[1] / frame.camera.height)
        images.append(resize_to_input(frame.rgb, image_size))
        labels.append(frame_labels(frame, scale))
    return np.stack(images), labels


def build_training_data(plan: DataPlan, cache_dir: Path, workers: int = 0) -> tuple[np.ndarray, list[dict]]:
    """Images (N, h, w, 3) uint8 and per-image labels for ``plan``, from the cache when present."""
    cache_dir = resumable_output_dir(cache_dir, "detector-data-cache")
    images_path, labels_path = cache_dir / f"images_{plan.key}.npy", cache_dir / f"labels_{plan.key}.json"
    if images_path.exists() and labels_path.exists():
        return np.load(images_path, mmap_mode="r"), json.loads(labels_path.read_text())["labels"]
    jobs = plan.jobs
    workers = workers or min(len(jobs), os.cpu_count() or 1)
    chunks: list[np.ndarray] = []
    labels: list[dict] = []
    started = time.perf_counter()
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        for images, clip_labels in progress(
            pool.imap(_render_clip, jobs), total=len(jobs), desc="render training clips", unit="clip"
        ):
            chunks.append(images)
            labels.extend(clip_labels)
    stacked = np.concatenate(chunks)
    tmp_images, tmp_labels = images_path.with_suffix(".tmp.npy"), labels_path.with_suffix(".tmp")
    np.save(tmp_images, stacked)
    render_s = round(time.perf_counter() - started, 1)
    tmp_labels.write_text(
        json.dumps({"plan": asdict(plan), "workers": workers, "render_seconds": render_s, "labels": labels})
    )
    os.replace(tmp_images, images_path)
    os.replace(tmp_labels, labels_path)
    return stacked, labels
