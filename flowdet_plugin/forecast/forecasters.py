"""Two forecasters of a result's boxes at a later time (the consumer runs them, not the detector's processor).

- ``shift_by_flow``: each box moved by its own image motion (``box_motion``) over the horizon,
  damped by ``gain``: centre += gain h (dx, dy), size *= 1 + gain h (sx, sy), h in frames. An edge
  lying on the image border stays there (the border cuts the object; it does not move with it).
  Boxes are clipped to the image.
- ``KalmanForecaster``: the baseline of *Towards Streaming Perception* (Li, Wang, Ramanan, ECCV
  2020): a constant-velocity Kalman filter per track on (cx, cy, w, h) [px], results associated to
  the tracks predicted to their capture time greedily by IoU (>= ``min_iou``). At a query time it
  gives the tracks seen in the newest result, predicted to that time. It needs no flow.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flowdet_plugin.scoring.matching import iou_matrix
from flowdet_plugin.types import Detections

BORDER_PX = 1.0  # an edge within this of the image border [px] is taken to lie on it


def _with_boxes(dets: Detections, boxes: np.ndarray) -> Detections:
    return Detections(
        boxes=boxes.astype(np.float32),
        scores=dets.scores,
        class_ids=dets.class_ids,
        grid=dets.grid,
        cells=dets.cells,
        anchors=dets.anchors,
        class_names=dets.class_names,
    )


def shrink(values: np.ndarray, deadband: float) -> np.ndarray:
    """Soft threshold: each value moved ``deadband`` towards 0, and 0 within it (motion below the flow's noise)."""
    return np.sign(values) * np.maximum(np.abs(values) - deadband, 0.0)


def shift_by_flow(
    dets: Detections,
    motion: np.ndarray,
    horizon_frames: float,
    *,
    image_wh: tuple[int, int],
    gain: float,
    deadband_px: float = 0.0,
) -> Detections:
    """``dets`` moved ``horizon_frames`` ahead by their per-box ``motion`` (N x 4: dx, dy, sx, sy per frame).

    ``deadband_px`` [px per frame] shrinks the translation towards 0 (``shrink``) and the growth by
    the same amount relative to the box's half size, so that flow noise on slow boxes moves nothing.
    """
    if not len(dets) or horizon_frames <= 0:
        return dets
    w_img, h_img = image_wh
    b = dets.boxes.astype(np.float64)
    half_size = np.maximum(np.column_stack([b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]]) / 2, 1.0)
    motion = np.column_stack(
        [
            shrink(motion[:, :2].astype(np.float64), deadband_px),
            shrink(motion[:, 2:].astype(np.float64), deadband_px / half_size),
        ]
    )
    k = gain * horizon_frames
    cx, cy = (b[:, 0] + b[:, 2]) / 2 + k * motion[:, 0], (b[:, 1] + b[:, 3]) / 2 + k * motion[:, 1]
    half_w = (b[:, 2] - b[:, 0]) / 2 * np.maximum(1.0 + k * motion[:, 2], 0.0)
    half_h = (b[:, 3] - b[:, 1]) / 2 * np.maximum(1.0 + k * motion[:, 3], 0.0)
    moved = np.column_stack([cx - half_w, cy - half_h, cx + half_w, cy + half_h])
    for col, edge, limit in ((0, 0.0, 0.0), (1, 0.0, 0.0), (2, w_img, w_img), (3, h_img, h_img)):
        on_border = np.abs(b[:, col] - edge) <= BORDER_PX
        moved[on_border, col] = limit
    moved[:, [0, 2]] = np.clip(moved[:, [0, 2]], 0.0, w_img)
    moved[:, [1, 3]] = np.clip(moved[:, [1, 3]], 0.0, h_img)
    return _with_boxes(dets, moved)


def _to_state(boxes: np.ndarray) -> np.ndarray:
    """xyxy -> (cx, cy, w, h)."""
    return np.column_stack(
        [
            (boxes[:, 0] + boxes[:, 2]) / 2,
            (boxes[:, 1] + boxes[:, 3]) / 2,
            boxes[:, 2] - boxes[:, 0],
            boxes[:, 3] - boxes[:, 1],
        ]
    )


def _to_box(state: np.ndarray) -> np.ndarray:
    cx, cy, w, h = state[:4]
    w, h = max(w, 0.0), max(h, 0.0)
    return np.array([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2])


@dataclass
class _Track:
    x: np.ndarray  # (cx, cy, w, h) [px] and their rates [px / s]
    p: np.ndarray  # 8 x 8 covariance
    t: float  # time of the state [s]
    score: float
    class_id: int
    misses: int = 0


@dataclass(kw_only=True)
class KalmanForecaster:
    """Constant-velocity box tracks over a stream of results; see the module docstring.

    ``accel_px_s2``: the process noise (white acceleration [px / s^2]); measurement noise is
    ``noise_px`` plus ``noise_rel`` of the box size; a track unmatched in ``max_misses`` + 1 results
    in a row is dropped.
    """

    class_names: tuple[str, ...]
    image_wh: tuple[int, int]
    min_iou: float = 0.3
    accel_px_s2: float = 300.0
    noise_px: float = 2.0
    noise_rel: float = 0.05
    max_misses: int = 1
    tracks: list[_Track] = field(default_factory=list)

    def _predicted(self, track: _Track, t: float) -> tuple[np.ndarray, np.ndarray]:
        dt = max(t - track.t, 0.0)
        f = np.eye(8)
        f[:4, 4:] = dt * np.eye(4)
        g = np.concatenate([np.full(4, dt * dt / 2), np.full(4, dt)])
        q = np.outer(g, g) * np.kron(np.ones((2, 2)), np.eye(4)) * self.accel_px_s2**2
        return f @ track.x, f @ track.p @ f.T + q

    def update(self, t_capture: float, dets: Detections) -> None:
        """Fold in a result computed on the frame captured at ``t_capture`` [s] (results in arrival order)."""
        boxes = dets.boxes.astype(np.float64).reshape(-1, 4)
        predicted = [self._predicted(tr, t_capture) for tr in self.tracks]
        track_boxes = np.array([_to_box(x) for x, _ in predicted]).reshape(-1, 4)
        iou = iou_matrix(track_boxes, boxes)
        matched_tracks, matched_dets = set(), set()
        for flat in np.argsort(-iou, axis=None, kind="stable"):
            i, j = divmod(int(flat), iou.shape[1])
            if iou[i, j] < self.min_iou:
                break
            if i in matched_tracks or j in matched_dets:
                continue
            matched_tracks.add(i)
            matched_dets.add(j)
            self._correct(self.tracks[i], *predicted[i], _to_state(boxes[j : j + 1])[0], t_capture)
            self.tracks[i].score, self.tracks[i].class_id = float(dets.scores[j]), int(dets.class_ids[j])
        for i, track in enumerate(self.tracks):
            if i not in matched_tracks:
                track.misses += 1
        self.tracks = [tr for tr in self.tracks if tr.misses <= self.max_misses]
        for j in range(len(boxes)):
            if j not in matched_dets:
                z = _to_state(boxes[j : j + 1])[0]
                r = self._measurement_noise(z)
                p = np.diag(np.concatenate([np.diag(r), np.full(4, (0.5 * max(z[2], z[3])) ** 2 * 4)]))
                self.tracks.append(
                    _Track(
                        np.concatenate([z, np.zeros(4)]), p, t_capture, float(dets.scores[j]), int(dets.class_ids[j])
                    )
                )

    def _measurement_noise(self, z: np.ndarray) -> np.ndarray:
        size = np.array([z[2], z[3], z[2], z[3]])
        return np.diag((self.noise_px + self.noise_rel * size) ** 2)

    def _correct(self, track: _Track, x: np.ndarray, p: np.ndarray, z: np.ndarray, t: float) -> None:
        h = np.hstack([np.eye(4), np.zeros((4, 4))])
        s = h @ p @ h.T + self._measurement_noise(z)
        k = p @ h.T @ np.linalg.inv(s)
        track.x = x + k @ (z - h @ x)
        track.p = (np.eye(8) - k @ h) @ p
        track.t, track.misses = t, 0

    def forecast(self, t: float) -> Detections:
        """The tracks seen in the newest result, predicted to ``t`` [s] (the state is not changed)."""
        live = [tr for tr in self.tracks if tr.misses == 0]
        w_img, h_img = self.image_wh
        boxes = np.array([_to_box(self._predicted(tr, t)[0]) for tr in live]).reshape(-1, 4)
        boxes[:, [0, 2]] = np.clip(boxes[:, [0, 2]], 0.0, w_img)
        boxes[:, [1, 3]] = np.clip(boxes[:, [1, 3]], 0.0, h_img)
        n = len(live)
        z = np.zeros(n, np.int64)
        return Detections(
            boxes=boxes.astype(np.float32),
            scores=np.array([tr.score for tr in live], np.float32),
            class_ids=np.array([tr.class_id for tr in live], np.int64),
            grid=z,
            cells=np.zeros((n, 2), np.int64),
            anchors=z.copy(),
            class_names=self.class_names,
        )
