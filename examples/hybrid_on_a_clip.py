"""Hybrid next to ODN on a held-out clip: what the flow map lowers, and what that finds.

    python examples/hybrid_on_a_clip.py [--scenario stop_and_go] [--seed 3] [--frames 45]
                                        [--ofen dis_ultrafast_x0.5] [--variant paper]

Runs the real-time ODN and Hybrid (same detector + OFEN + flow-map variant) on every frame,
prints found / required vehicles and false detections per regime for both, and writes
runs/example_hybrid.png: the last frame with ground truth (green), ODN (magenta), the detections
only Hybrid makes (cyan), and beside it the stride-8 threshold map (dark = lowered).
"""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

import cv2
import numpy as np

from flowdet_plugin.detectors import open_detector
from flowdet_plugin.flow import make_estimator
from flowdet_plugin.hybrid.detector import HybridDetector
from flowdet_plugin.scoring.matching import frame_boxes, match_frame
from flowdet_plugin.sources.clip import SimulatedClip
from scenarios.catalogue import load_scenario


def draw(image: np.ndarray, boxes: np.ndarray, colour: tuple[int, int, int]) -> None:
    for x0, y0, x1, y1 in boxes.astype(int):
        cv2.rectangle(image, (x0, y0), (x1, y1), colour, 1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="stop_and_go")
    parser.add_argument("--seed", type=int, default=3, help="held-out seed (< 10000)")
    parser.add_argument("--frames", type=int, default=45)
    parser.add_argument("--ofen", default="dis_ultrafast_x0.5")
    parser.add_argument("--variant", default="paper", choices=["paper", "minmax", "calibrated"])
    args = parser.parse_args()

    odn = open_detector("tiny")
    hybrid = HybridDetector(odn, make_estimator(args.ofen), 0.5, variant=args.variant)
    tally: Counter = Counter()
    for frame in SimulatedClip(load_scenario(args.scenario), seed=args.seed, frames=args.frames):
        plain = odn.detect(frame.rgb, 0.5)
        result = hybrid(frame)
        gt, ignore = frame_boxes(frame)
        regime = frame.regime.value
        tally[(regime, "required")] += len(gt)
        for name, dets in (("odn", plain), ("hybrid", result.detections)):
            counts = match_frame(dets.boxes, dets.scores, gt, ignore=ignore).counts()
            tally[(regime, name, "found")] += counts["found"]
            tally[(regime, name, "false")] += counts["false"]
    for regime in sorted({k[0] for k in tally}):
        n = tally[(regime, "required")]
        print(
            f"{regime:10s} required {n:4d} | "
            + " | ".join(
                f"{name}: found {tally[(regime, name, 'found')]:4d} "
                f"({tally[(regime, name, 'found')] / max(n, 1):.3f}), false {tally[(regime, name, 'false')]:3d}"
                for name in ("odn", "hybrid")
            )
        )

    image = cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR)
    draw(image, gt, (0, 200, 0))
    draw(image, plain.boxes, (255, 0, 255))
    plain_set = {tuple(np.round(b, 2)) for b in plain.boxes}
    extra = np.array([b for b in result.detections.boxes if tuple(np.round(b, 2)) not in plain_set]).reshape(-1, 4)
    draw(image, extra, (255, 255, 0))
    panel = np.full_like(image, 255)
    if result.thresholds is not None:
        finest = result.thresholds[0] / 0.5  # 1 = c_th, lower = lowered
        panel = cv2.applyColorMap(
            cv2.resize((255 * finest).astype(np.uint8), image.shape[1::-1], interpolation=cv2.INTER_NEAREST),
            cv2.COLORMAP_VIRIDIS,
        )
        cv2.putText(
            panel,
            f"{args.variant} thresholds / c_th (stride 8), min {finest.min():.2f}",
            (6, 16),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.45,
            (255, 255, 255),
        )
    out = Path("runs/example_hybrid.png")
    out.parent.mkdir(exist_ok=True)
    cv2.imwrite(str(out), np.hstack([image, panel]))
    print(f"wrote {out} (green: ground truth, magenta: ODN, cyan: only Hybrid; right: threshold map)")


if __name__ == "__main__":
    main()
