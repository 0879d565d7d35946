"""Another simulator's camera into flowdet: build Frames from images, intrinsics, pose and boxes.

    python examples/camera_adapter.py CLIP_DIR [--fps 15] [--policy lyapunov]

A CARLA or MetaDrive user has, per camera tick, an RGB image, the camera's intrinsics and pose, and
(from the simulator's actors) 2-D boxes of the vehicles. This example reads exactly that from a
folder (here one that `flowdet render` wrote, standing in for the other simulator's sensor output:
only each PNG, its record's intrinsics / pose and its visible boxes are used), builds the Frames by
hand and feeds them to the same perception step that `flowdet run` uses: ODN or Hybrid chosen per
frame by drift-plus-penalty. It prints each frame's decision and, where boxes were given, the
frame's recall at capture time.

The minimum a Frame needs is ``index``, ``t`` [s] and ``rgb`` (HxWx3 uint8); everything else may be
None. Give ``objects`` (a list, possibly empty) to have a frame scored; None means "not known".
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np

from flowdet_plugin.perception.step import PerceptionStep
from flowdet_plugin.scoring.matching import frame_boxes, match_frame
from flowdet_plugin.selection.operating_point import operating_setup
from flowdet_plugin.types import Box3D, CameraModel, Frame, GroundTruthObject


def object_from_box(track_id: int, box: list[float], category: str = "car") -> GroundTruthObject:
    """A vehicle known only by its visible 2-D box [px]: what matching needs; the 3-D fields unknown (NaN)."""
    nan = float("nan")
    x0, y0, x1, y1 = (float(v) for v in box)
    return GroundTruthObject(
        track_id=track_id,
        category=category,
        visible_box=(x0, y0, x1, y1),
        amodal_box=(x0, y0, x1, y1),
        visible_pixels=int((x1 - x0) * (y1 - y0)),
        truncation=0.0,
        visible_fraction=1.0,
        distance=nan,
        range_rate=nan,
        relative_velocity=(nan, nan),
        ignore=False,
        box3d=Box3D((nan, nan, nan), (nan, nan, nan), nan),
    )


def camera_frame(
    index: int,
    fps: float,
    rgb: np.ndarray,
    intrinsics: dict | None = None,
    camera_to_world: np.ndarray | None = None,
    boxes: list[tuple[list[float], str]] | None = None,
) -> Frame:
    """A Frame from one camera tick of another simulator. ``intrinsics``: fx, fy, cx, cy [px] (and near / far
    [m]); ``camera_to_world``: 4x4, OpenCV camera axes; ``boxes``: (visible box [px], category) per vehicle."""
    h, w = rgb.shape[:2]
    camera = None
    if intrinsics is not None:
        pose = np.eye(4) if camera_to_world is None else np.asarray(camera_to_world, float)
        camera = CameraModel(
            width=w,
            height=h,
            fx=intrinsics["fx"],
            fy=intrinsics["fy"],
            cx=intrinsics["cx"],
            cy=intrinsics["cy"],
            near=intrinsics.get("near", 0.1),
            far=intrinsics.get("far", 1000.0),
            camera_to_world=pose,
        )
    objects = None if boxes is None else [object_from_box(i, box, cat) for i, (box, cat) in enumerate(boxes)]
    return Frame(
        index=index,
        t=index / fps,
        scenario="other-simulator",
        seed=None,
        rgb=rgb,
        depth=None,
        instance_ids=None,
        camera=camera,
        ego=None,
        objects=objects,
        regime=None,
    )


def sensor_ticks(folder: Path):
    """(image, intrinsics, pose, boxes) per tick, as another simulator's callbacks would hand them over."""
    for line in (folder / "frames.jsonl").read_text().splitlines():
        rec = json.loads(line)
        rgb = cv2.cvtColor(cv2.imread(str(folder / rec["file_name"])), cv2.COLOR_BGR2RGB)
        cam = rec["camera"]
        boxes = [(o["visible_box"], o["category"]) for o in rec["objects"] if o["visible_box"] and not o["ignore"]]
        yield rgb, {k: cam[k] for k in ("fx", "fy", "cx", "cy", "near", "far")}, cam["camera_to_world"], boxes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("clip", type=Path, help="a folder with frames.jsonl and frames/ (e.g. from flowdet render)")
    parser.add_argument("--fps", type=float, default=15.0, help="the camera's frame rate [frames/s]")
    parser.add_argument("--policy", default="lyapunov")
    args = parser.parse_args()

    setup = operating_setup(args.fps)
    selection, profile = setup.selection, setup.profile
    step = PerceptionStep(selection, args.policy, "model", profile=profile, fps=args.fps)
    found = objects = 0
    for index, (rgb, intrinsics, pose, boxes) in enumerate(sensor_ticks(args.clip)):
        frame = camera_frame(index, args.fps, rgb, intrinsics, pose, boxes)
        dets, decision = step(frame)
        line = f"frame {index:4d}  t={frame.t:6.3f} s  {decision.action:7s}  Q={decision.backlog_after:6.2f}"
        if frame.objects is not None and not decision.skipped:
            required, ignore = frame_boxes(frame)
            match = match_frame(dets.boxes, dets.scores, required, ignore=ignore)
            found, objects = found + int(match.gt_matched.sum()), objects + len(required)
            line += f"  vehicles {len(required):2d}  found {int(match.gt_matched.sum()):2d}"
        print(line)
    if objects:
        print(f"capture recall {found / objects:.4f} ({found}/{objects})")


if __name__ == "__main__":
    main()
