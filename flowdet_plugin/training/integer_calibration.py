"""The integer ranges of a detector's exact numerics (``detectors/integer.py``), calibrated on training images.

Each convolution's range is the largest input magnitude it meets over ``CALIBRATION_IMAGES`` training images
(seeds >= 10000, never evaluated on), each read at every input size the detector runs at in the shipped action
sets (the network is fully convolutional; a coarser view meets other magnitudes). ``train-detector`` calibrates
on its own images at the end; ``flowdet calibrate-detector`` adds ranges to a weights file that has none.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from flowdet_plugin.detectors.integer import input_ranges
from flowdet_plugin.detectors.model import fuse_batchnorm, resize_to_input
from flowdet_plugin.detectors.network import GridDetector
from flowdet_plugin.detectors.weights import WeightsError, load_network, save_weights
from flowdet_plugin.training.config import DATA_IMAGE_SIZE
from flowdet_plugin.training.data import DataPlan, build_training_data

CALIBRATION_IMAGES = 96  # evenly spaced through the training images
INPUT_SCALES = (0.5, 0.75, 1.0, 1.25)  # of the design's input: 320x192 to 800x480 for tiny
BATCH = 8
# When no training images are at hand (`calibrate-detector`): one clip per catalogue scenario and approach scenes.
CALIBRATION_PLAN = DataPlan(
    scenarios=("cruise", "dense_traffic", "jam", "lead_brake", "roundabout", "stop_and_go"),
    seeds=(10000,),
    frames=240,
    frame_step=12,
    image_size=DATA_IMAGE_SIZE,
    approach_seeds=tuple(range(10000, 10008)),
    approach_frame_step=6,
)


def _views(images: np.ndarray, input_size: tuple[int, int]):
    """Batches (B, 3, h, w) float in [0, 1] of the calibration images at each input scale of ``input_size``."""
    picked = images[np.linspace(0, len(images) - 1, min(CALIBRATION_IMAGES, len(images))).round().astype(int)]
    for scale in INPUT_SCALES:
        size = tuple(int(round(d * scale / 32)) * 32 for d in input_size)
        for start in range(0, len(picked), BATCH):
            batch = np.stack([resize_to_input(np.asarray(im), size) for im in picked[start : start + BATCH]])
            yield torch.from_numpy(batch).permute(0, 3, 1, 2).double().div_(255.0)


def calibrate(net: GridDetector, images: np.ndarray, *, source: str) -> dict:
    """The ``integer`` record of ``save_weights`` for ``net`` from ``images`` (N, h, w, 3) uint8 training images;
    ``source`` says where the images come from."""
    if not len(images):
        raise ValueError("integer calibration: no images")
    size = (net.layout.input_width, net.layout.input_height)
    ranges = input_ranges(fuse_batchnorm(net), _views(images, size))
    calibration = {
        "images": int(min(CALIBRATION_IMAGES, len(images))),
        "input_scales": list(INPUT_SCALES),
        "source": source,
    }
    return {"ranges": ranges, "calibration": calibration}


def calibrate_weights(weights: Path, out: Path, cache_dir: Path, *, workers: int = 0) -> dict:
    """Copy ``weights`` to ``out`` (a new file) with integer ranges calibrated on ``CALIBRATION_PLAN``'s images;
    the calibration record."""
    weights, out = Path(weights), Path(out)
    if out.exists():
        raise WeightsError(f"--out {out}: exists; choose a new file (nothing was written)")
    if out.suffix != ".safetensors":
        raise WeightsError(f"--out {out}: expected a .safetensors file name")
    net, record = load_network(weights)
    images, _ = build_training_data(CALIBRATION_PLAN, cache_dir, workers)
    integer = calibrate(net, images, source=f"calibration plan {CALIBRATION_PLAN.key} (training seeds)")
    save_weights(out, net, record["training"], integer=integer)
    return integer
