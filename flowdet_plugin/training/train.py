"""Train a registered detector design on simulator data (seeds >= 10000).

Seeded end to end (data order, augmentation, initialisation), resumable from ``DIR/checkpoint.pt``
(written atomically after every epoch), with a progress bar, an EMA of the weights (what is
exported), and the CUDA device when one is present. ``init`` starts from another weights file of
the same design (its tensors; the anchors are fitted again on this run's data, at this design's
input). The result is ``DIR/<model>.safetensors`` plus ``DIR/training.json``.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from flowdet_plugin.common.file_digest import file_digest
from flowdet_plugin.common.machine import machine_info
from flowdet_plugin.common.progress import progress
from flowdet_plugin.detectors.architectures import ANCHORS_PER_CELL, DESIGNS
from flowdet_plugin.detectors.layout import DenseLayout, GridSpec
from flowdet_plugin.detectors.network import ArchSpec, GridDetector, count_macs
from flowdet_plugin.detectors.weights import load_network, read_metadata, save_weights
from flowdet_plugin.export.staging import output_lock, resumable_output_dir
from flowdet_plugin.scoring.coco_format import CATEGORIES
from flowdet_plugin.training.augment import AugmentConfig, augment
from flowdet_plugin.training.config import DATA_IMAGE_SIZE, TrainConfig
from flowdet_plugin.training.data import build_training_data
from flowdet_plugin.training.integer_calibration import calibrate
from flowdet_plugin.training.loss import detection_loss


def fit_anchors(wh: np.ndarray, count: int, seed: int = 0, *, iterations: int = 30) -> np.ndarray:
    """k-means on box sizes with 1 - IoU distance (YOLOv2); ``count`` anchors (w, h) [px] sorted by area."""
    rng = np.random.default_rng(seed)
    wh = wh[(wh > 0).all(1)]
    if len(wh) < count:
        raise ValueError(f"need at least {count} training boxes to fit anchors, got {len(wh)}")
    centres = wh[rng.choice(len(wh), count, replace=False)]
    for _ in range(iterations):
        inter = np.minimum(wh[:, None], centres[None]).prod(2)
        iou = inter / (wh.prod(1)[:, None] + centres.prod(1)[None] - inter)
        assign = iou.argmax(1)
        centres = np.stack([np.median(wh[assign == k], 0) if (assign == k).any() else centres[k] for k in range(count)])
    return centres[np.argsort(centres.prod(1))]


def build_layout(model: str, labels: list[dict], seed: int) -> DenseLayout:
    """The design's layout with anchors fitted to the training boxes as they appear at its input."""
    design = DESIGNS[model]
    to_input = design.input_size[0] / DATA_IMAGE_SIZE[0]
    boxes = to_input * np.array([b[1:] for lab in labels for b in lab["boxes"]], np.float64).reshape(-1, 4)
    anchors = fit_anchors(boxes[:, 2:] - boxes[:, :2], len(design.strides) * ANCHORS_PER_CELL, seed)
    grids = [
        GridSpec(
            stride=s, anchors=tuple(map(tuple, np.round(anchors[i * ANCHORS_PER_CELL : (i + 1) * ANCHORS_PER_CELL], 2)))
        )
        for i, s in enumerate(design.strides)
    ]
    w, h = design.input_size
    return DenseLayout(input_width=w, input_height=h, class_names=CATEGORIES, grids=grids)


def make_batch(
    images: np.ndarray,
    labels: list[dict],
    indices: np.ndarray,
    *,
    rng: np.random.Generator,
    out_size: tuple[int, int],
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Augmented batch: images (B, 3, h, w) in [0, 1], targets (n, 6) [img, cls, cx, cy, w, h], ignore (m, 5)."""
    views, targets, ignores = [], [], []
    for b, i in enumerate(indices):
        lab = labels[i]
        image, boxes, ignore = augment(
            np.asarray(images[i]),
            np.asarray(lab["boxes"], np.float32).reshape(-1, 5),
            np.asarray(lab["ignore"], np.float32).reshape(-1, 4),
            rng=rng,
            out_size=out_size,
        )
        views.append(image)
        if len(boxes):
            cxcywh = np.concatenate([(boxes[:, 1:3] + boxes[:, 3:5]) / 2, boxes[:, 3:5] - boxes[:, 1:3]], 1)
            targets.append(np.concatenate([np.full((len(boxes), 1), b), boxes[:, :1], cxcywh], 1))
        if len(ignore):
            ignores.append(np.concatenate([np.full((len(ignore), 1), b), ignore], 1))
    x = torch.from_numpy(np.stack(views)).permute(0, 3, 1, 2).float().div_(255.0)
    t = torch.from_numpy(np.concatenate(targets)).float() if targets else torch.zeros(0, 6)
    ig = torch.from_numpy(np.concatenate(ignores)).float() if ignores else torch.zeros(0, 5)
    return x, t, ig


class WeightEMA:
    """Exponential moving average of a model's parameters and buffers, decay ramped up over the
    first ~``ramp`` updates (our runs are a few thousand steps, not YOLOv5's 100k)."""

    def __init__(self, net: GridDetector, decay: float, ramp: float = 200.0) -> None:
        self.net = GridDetector(net.arch, net.layout)
        self.net.load_state_dict(net.state_dict())
        self.net.eval().requires_grad_(False)
        self.decay, self.ramp, self.updates = decay, ramp, 0

    def update(self, net: GridDetector) -> None:
        """Moves the average towards ``net``'s current weights (integer buffers copied as they are)."""
        self.updates += 1
        d = self.decay * (1 - math.exp(-self.updates / self.ramp))
        with torch.no_grad():
            src = net.state_dict()
            for k, v in self.net.state_dict().items():
                if v.dtype.is_floating_point:
                    v.mul_(d).add_(src[k].detach().to(v.device), alpha=1 - d)
                else:
                    v.copy_(src[k])


def _check_init(model: str, path: Path) -> None:
    """An error naming ``path`` unless it is a weights file of ``model``'s design and classes."""
    if not path.is_file():
        raise ValueError(f"init: {path} is not a file")
    record = read_metadata(path)
    arch, want = ArchSpec(**record["arch"]), DESIGNS[model].arch
    if arch != want or tuple(record["layout"]["class_names"]) != CATEGORIES:
        raise ValueError(f"init: {path} is another design ({arch}); it must be {want}")


def _load_init(net: GridDetector, path: Path) -> None:
    """Copy the tensors of ``path`` (checked by ``_check_init``) into ``net``."""
    source, _ = load_network(path)
    net.load_state_dict(source.state_dict())


def _lr_at(step: int, total: int, cfg: TrainConfig) -> float:
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    progress = (step - cfg.warmup_steps) / max(1, total - cfg.warmup_steps)
    return cfg.lr * (0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * progress)))


def _param_groups(net: GridDetector, weight_decay: float) -> list[dict]:
    decay = [p for n, p in net.named_parameters() if p.ndim == 4]
    other = [p for n, p in net.named_parameters() if p.ndim != 4]
    return [{"params": decay, "weight_decay": weight_decay}, {"params": other, "weight_decay": 0.0}]


def train_detector(
    cfg: TrainConfig, out: Path, cache_dir: Path, *, command: str = "", device: str | None = None, workers: int = 0
) -> Path:
    """Train (or resume) into ``out``, holding its lock (a second run into it is refused); returns the
    exported weights path."""
    if cfg.model not in DESIGNS:
        raise ValueError(f"model: unknown design {cfg.model!r}; choose from {', '.join(DESIGNS)}")
    if cfg.init is not None and cfg.init_sha256 is None:
        _check_init(cfg.model, Path(cfg.init))  # before any folder is made or any data rendered
        cfg = cfg.model_copy(update={"init_sha256": file_digest(Path(cfg.init))})
    with output_lock(Path(out)):
        folder = resumable_output_dir(out, "train-detector")
        return _train_into(cfg, folder, cache_dir, command=command, device=device, workers=workers)


def _train_into(
    cfg: TrainConfig, out: Path, cache_dir: Path, *, command: str, device: str | None, workers: int
) -> Path:
    """The epoch loop into ``out`` (resumed from its checkpoint), then the EMA weights and training.json."""
    device = device or ("cuda" if torch.cuda.is_available() else "cpu")
    torch.set_num_threads(os.cpu_count() or 1)
    images, labels = build_training_data(cfg.data_plan(), cache_dir, workers)
    if cfg.max_images:
        images, labels = images[: cfg.max_images], labels[: cfg.max_images]
    torch.manual_seed(cfg.seed)
    layout = build_layout(cfg.model, labels, cfg.seed)
    net = GridDetector(DESIGNS[cfg.model].arch, layout)
    if cfg.init is not None:
        _load_init(net, Path(cfg.init))
    net = net.to(device)
    ema = WeightEMA(net, cfg.ema_decay)
    optimizer = torch.optim.AdamW(_param_groups(net, cfg.weight_decay), lr=cfg.lr)
    checkpoint, start_epoch, history, elapsed = out / "checkpoint.pt", 0, [], 0.0
    if checkpoint.exists():
        start_epoch, history, elapsed = _resume(checkpoint, cfg, net=net, ema=ema, optimizer=optimizer, device=device)
    ema.net.to(device)
    for epoch in range(start_epoch, cfg.epochs):
        t0 = time.perf_counter()
        net.train()
        losses = _epoch(
            cfg, epoch, (images, labels), net=net, ema=ema, optimizer=optimizer, layout=layout, device=device
        )
        elapsed += time.perf_counter() - t0
        history.append({"epoch": epoch + 1, "loss": float(np.mean(losses)), "elapsed_s": round(elapsed, 1)})
        state = {
            "config": cfg.model_dump(mode="json"),
            "net": net.state_dict(),
            "ema": ema.net.state_dict(),
            "ema_updates": ema.updates,
            "optimizer": optimizer.state_dict(),
            "epoch": epoch + 1,
            "history": history,
            "elapsed_s": elapsed,
        }
        torch.save(state, checkpoint.with_suffix(".tmp"))
        checkpoint.with_suffix(".tmp").replace(checkpoint)
    training = _training_record(
        cfg, labels, net=net, ema=ema, history=history, elapsed=elapsed, device=device, command=command
    )
    weights = out / f"{cfg.model}.safetensors"
    integer = calibrate(ema.net.cpu(), images, source="its own training images")
    save_weights(weights, ema.net, training, integer=integer)
    (out / "training.json").write_text(json.dumps(training, indent=2))
    return weights


def _epoch(cfg: TrainConfig, epoch: int, data: tuple[list, list], *, net, ema, optimizer, layout, device: str) -> list:
    """One pass over the training images (``data``: images and labels) in this epoch's seeded order, with its
    seeded augmentation; the loss per image of each batch."""
    images, labels = data
    steps_per_epoch = max(1, len(labels) // cfg.batch_size)
    total_steps = steps_per_epoch * cfg.epochs
    order = np.random.default_rng([cfg.seed, epoch]).permutation(len(labels))
    rng = np.random.default_rng([cfg.seed, epoch, 1])
    losses = []
    bar = progress(range(steps_per_epoch), desc=f"train {cfg.model} epoch {epoch + 1}/{cfg.epochs}", unit="batch")
    for i in bar:
        step = epoch * steps_per_epoch + i
        for group in optimizer.param_groups:
            group["lr"] = _lr_at(step, total_steps, cfg)
        batch = order[i * cfg.batch_size : (i + 1) * cfg.batch_size]
        x, t, ig = make_batch(images, labels, batch, rng=rng, out_size=DESIGNS[cfg.model].input_size)
        loss, parts = detection_loss(net(x.to(device)), t, ig, layout=layout)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 10.0)
        optimizer.step()
        ema.update(net)
        losses.append(float(loss.detach()) / len(x))
        bar.set_postfix(loss=f"{np.mean(losses[-50:]):.3f}", **{k: f"{v:.3f}" for k, v in parts.items()})
    return losses


def _resume(checkpoint: Path, cfg: TrainConfig, *, net, ema, optimizer, device: str) -> tuple[int, list, float]:
    """Load a checkpoint of the same settings into the net, its EMA and the optimiser; the epoch to start at,
    the loss history and the seconds trained so far."""
    state = torch.load(checkpoint, map_location=device, weights_only=True)
    if state["config"] != cfg.model_dump(mode="json"):
        raise ValueError(f"{checkpoint}: was written by a run with different settings; use another --out or delete it")
    net.load_state_dict(state["net"])
    ema.net.load_state_dict(state["ema"])
    ema.updates = int(state["ema_updates"])
    optimizer.load_state_dict(state["optimizer"])
    print(f"resuming {cfg.model} from epoch {int(state['epoch'])} of {cfg.epochs}")
    return int(state["epoch"]), list(state["history"]), float(state["elapsed_s"])


def _training_record(
    cfg: TrainConfig, labels: list, *, net, ema, history: list, elapsed: float, device: str, command: str
) -> dict:
    """training.json (and the weights' metadata): the settings, data, loss history, machine and network size."""
    return {
        "config": cfg.model_dump(mode="json"),
        "images": len(labels),
        "boxes": int(sum(len(lab["boxes"]) for lab in labels)),
        "data_plan_key": cfg.data_plan().key,
        "history": history,
        "train_seconds": round(elapsed, 1),
        "device": str(device),
        "machine": machine_info(),
        "augment": asdict(AugmentConfig()),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "command": command,
        "parameters": int(sum(p.numel() for p in net.parameters())),
        "macs": count_macs(ema.net.cpu()),
    }
