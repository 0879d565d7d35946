"""Run the shipped real-time detector on a held-out clip and compare it with ground truth.

    python examples/detect_on_a_clip.py [--scenario stop_and_go] [--seed 3] [--frames 60]

Prints per frame the ego regime, ground-truth vehicles and detections at c_th = 0.5, then recall
per regime, and writes the last frame with both drawn to runs/example_detections.png.
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import cv2

from flowdet_plugin.detectors import open_detector
from flowdet_plugin.scoring.matching import frame_boxes, match_frame
from flowdet_plugin.sources.clip import SimulatedClip
from scenarios.catalogue import load_scenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="stop_and_go")
    parser.add_argument("--seed", type=int, default=3, help="held-out seed (< 10000)")
    parser.add_argument("--frames", type=int, default=60)
    args = parser.parse_args()

    detector = open_detector("tiny")
    found, required = defaultdict(int), defaultdict(int)
    for frame in SimulatedClip(load_scenario(args.scenario), seed=args.seed, frames=args.frames):
        dets = detector.detect(frame.rgb, 0.5)
        gt, ignore = frame_boxes(frame)
        match = match_frame(dets.boxes, dets.scores, gt, ignore=ignore)
        found[frame.regime.value] += int(match.gt_matched.sum())
        required[frame.regime.value] += len(gt)
        print(
            f"t={frame.t:5.2f}s {frame.regime.value:10s} ego {frame.ego.speed:5.1f} m/s  vehicles {len(gt):2d}  "
            f"detections {len(dets):2d}  found {int(match.gt_matched.sum()):2d}"
        )
    for regime in required:
        print(
            f"recall@0.5 {regime:10s} {found[regime] / max(1, required[regime]):.3f} "
            f"({found[regime]}/{required[regime]})"
        )

    image = cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR)
    for box in gt:
        cv2.rectangle(image, tuple(int(v) for v in box[:2]), tuple(int(v) for v in box[2:]), (0, 200, 0), 1)
    for box, score, name in zip(dets.boxes, dets.scores, (dets.class_names[c] for c in dets.class_ids)):
        x0, y0, x1, y1 = (int(v) for v in box)
        cv2.rectangle(image, (x0, y0), (x1, y1), (255, 0, 255), 1)
        cv2.putText(image, f"{name} {score:.2f}", (x0, max(8, y0 - 2)), cv2.FONT_HERSHEY_SIMPLEX, 0.3, (255, 0, 255))
    out = Path("runs/example_detections.png")
    out.parent.mkdir(exist_ok=True)
    cv2.imwrite(str(out), image)
    print(f"wrote {out} (green: ground truth, magenta: detections)")


if __name__ == "__main__":
    main()
