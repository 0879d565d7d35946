"""Training loss for the dense grid layout (YOLOv5-style target assignment).

A ground-truth box is assigned, on every grid, to each anchor whose shape is within a factor
``ANCHOR_RATIO`` of the box's, at the cell holding the box centre and the two neighbouring cells
nearest to the centre (more positives, faster convergence). Box loss is 1 - CIoU on positives;
objectness is BCE against the (detached) IoU of the predicted box at positives and 0 elsewhere,
except in cells whose centre lies inside an ``ignore`` region (tiny or mostly occluded vehicles),
where objectness is not penalised; class loss is BCE on positives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch.nn import functional as F

from flowdet_plugin.detectors.layout import BOX_FIELDS, DenseLayout

ANCHOR_RATIO = 4.0
GRID_BALANCE = (4.0, 1.0, 0.4, 0.1)  # objectness weight per grid, finest first


@dataclass(frozen=True)
class LossWeights:
    """Weights of the box, objectness and class terms in the total loss."""

    box: float = 0.05
    objectness: float = 1.0
    classes: float = 0.25


def ciou(p: torch.Tensor, t: torch.Tensor, eps: float = 1e-7) -> torch.Tensor:
    """Complete IoU of boxes given as (cx, cy, w, h), row by row."""
    p0, p1 = p[:, :2] - p[:, 2:] / 2, p[:, :2] + p[:, 2:] / 2
    t0, t1 = t[:, :2] - t[:, 2:] / 2, t[:, :2] + t[:, 2:] / 2
    wh = (torch.minimum(p1, t1) - torch.maximum(p0, t0)).clamp(min=0)
    inter = wh[:, 0] * wh[:, 1]
    union = p[:, 2] * p[:, 3] + t[:, 2] * t[:, 3] - inter + eps
    iou = inter / union
    enclose = torch.maximum(p1, t1) - torch.minimum(p0, t0)
    c2 = (enclose**2).sum(1) + eps
    rho2 = ((p[:, :2] - t[:, :2]) ** 2).sum(1)
    v = (4 / math.pi**2) * (torch.atan(t[:, 2] / (t[:, 3] + eps)) - torch.atan(p[:, 2] / (p[:, 3] + eps))) ** 2
    with torch.no_grad():
        alpha = v / (v - iou + 1 + eps)
    return iou - (rho2 / c2 + v * alpha)


def _ignore_mask(ignore: torch.Tensor, batch: int, rows: int, cols: int, stride: int) -> torch.Tensor:
    """(B, rows, cols): True where a cell centre lies in an ignore box; ``ignore`` (n, 5) [img, x0, y0, x1, y1]."""
    mask = torch.zeros(batch, rows, cols, dtype=torch.bool)
    for img, x0, y0, x1, y1 in ignore.tolist():
        c0, c1 = max(0, math.ceil(x0 / stride - 0.5)), min(cols, math.floor(x1 / stride - 0.5) + 1)
        r0, r1 = max(0, math.ceil(y0 / stride - 0.5)), min(rows, math.floor(y1 / stride - 0.5) + 1)
        if c1 > c0 and r1 > r0:
            mask[int(img), r0:r1, c0:c1] = True
    return mask


def _assigned_cells(t: torch.Tensor, anchors: torch.Tensor, *, stride: int, rows: int, cols: int):
    """Which (image, anchor, row, col) of one grid answers for which target ``t`` (n, 6): every anchor within
    ``ANCHOR_RATIO`` of the box's size, at the centre's cell and the neighbours on the centre's side; returns the
    index tensors, the matched targets and their centres [grid units]."""
    ratio = t[None, :, 4:6] / anchors[:, None, :]  # (K, n, 2)
    match = torch.maximum(ratio, 1 / ratio).amax(2) < ANCHOR_RATIO  # (K, n)
    a_idx, t_idx = match.nonzero(as_tuple=True)
    tm = t[t_idx]
    gxy = tm[:, 2:4] / stride  # centre in grid units
    frac = gxy % 1.0
    near = torch.stack(
        [
            torch.ones_like(frac[:, 0], dtype=torch.bool),
            (frac[:, 0] < 0.5) & (gxy[:, 0] > 1),
            (frac[:, 1] < 0.5) & (gxy[:, 1] > 1),
            (frac[:, 0] > 0.5) & (gxy[:, 0] < cols - 1),
            (frac[:, 1] > 0.5) & (gxy[:, 1] < rows - 1),
        ]
    )  # (5, m)
    # candidate cells: the centre's, then left / up if the centre is in that half, right / down likewise
    shift = torch.tensor([[0.0, 0.0], [-1.0, 0.0], [0.0, -1.0], [1.0, 0.0], [0.0, 1.0]], device=t.device)
    sel_o, sel_m = near.nonzero(as_tuple=True)
    cell = (gxy[sel_m].floor() + shift[sel_o]).long()
    ci = cell[:, 0].clamp(0, cols - 1)
    ri = cell[:, 1].clamp(0, rows - 1)
    ai, tm = a_idx[sel_m], tm[sel_m]
    return tm[:, 0].long(), ai, ri, ci, tm, gxy[sel_m]


def detection_loss(
    outputs: list[torch.Tensor],
    targets: torch.Tensor,
    ignore: torch.Tensor,
    *,
    layout: DenseLayout,
    weights: LossWeights = LossWeights(),
) -> tuple[torch.Tensor, dict[str, float]]:
    """Loss of a batch.

    ``outputs``: raw grids (B, K*(5+C), rows, cols). ``targets``: (n, 6) float
    ``[image index, class, cx, cy, w, h]`` [px of network input]. ``ignore``: (n_i, 5)
    ``[image index, x0, y0, x1, y1]`` [px]. Returns (scalar loss, components).
    """
    device = outputs[0].device
    c = layout.num_classes
    box_loss = torch.zeros((), device=device)
    obj_loss = torch.zeros((), device=device)
    cls_loss = torch.zeros((), device=device)
    for g, (out, spec) in enumerate(zip(outputs, layout.grids)):
        b, _, rows, cols = out.shape
        k = spec.num_anchors
        pred = out.view(b, k, BOX_FIELDS + c, rows, cols).permute(0, 1, 3, 4, 2)  # (B, K, rows, cols, 5+C)
        obj_target = torch.zeros(pred.shape[:4], device=device)
        if len(targets):
            anchors = torch.tensor(spec.anchors, device=device, dtype=torch.float32)  # (K, 2) px
            bi, ai, ri, ci, tm, gxy = _assigned_cells(
                targets.to(device), anchors, stride=spec.stride, rows=rows, cols=cols
            )
            p = pred[bi, ai, ri, ci]  # (m, 5+C)
            pxy = p[:, :2].sigmoid() * 2 - 0.5
            pwh = (p[:, 2:4].sigmoid() * 2) ** 2 * anchors[ai] / spec.stride
            target_box = torch.cat([gxy - torch.stack([ci, ri], 1).float(), tm[:, 4:6] / spec.stride], 1)
            iou = ciou(torch.cat([pxy, pwh], 1), target_box)
            box_loss = box_loss + (1.0 - iou).mean()
            obj_target[bi, ai, ri, ci] = iou.detach().clamp(0).to(obj_target.dtype)
            onehot = F.one_hot(tm[:, 1].long(), c).float()
            cls_loss = cls_loss + F.binary_cross_entropy_with_logits(p[:, BOX_FIELDS:], onehot)
        obj_weight = torch.ones_like(obj_target)
        if len(ignore):
            masked = _ignore_mask(ignore, b, rows, cols, spec.stride).to(device)[:, None].expand_as(obj_target)
            obj_weight = torch.where(masked & (obj_target == 0), torch.zeros_like(obj_weight), obj_weight)
        bce = F.binary_cross_entropy_with_logits(pred[..., 4], obj_target, reduction="none")
        obj_loss = obj_loss + GRID_BALANCE[min(g, len(GRID_BALANCE) - 1)] * (
            bce * obj_weight
        ).sum() / obj_weight.sum().clamp(min=1)
    total = weights.box * box_loss + weights.objectness * obj_loss + weights.classes * cls_loss
    batch = outputs[0].shape[0]
    parts = {"box": float(box_loss.detach()), "obj": float(obj_loss.detach()), "cls": float(cls_loss.detach())}
    return total * batch, parts
