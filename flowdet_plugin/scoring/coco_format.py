"""COCO instances export of Frames (visible boxes; ignored objects as iscrowd=1)."""

from __future__ import annotations

from flowdet_plugin.types import Detections, Frame
from scenarios.vehicle_models import CATEGORIES  # the class names: one place

CATEGORY_IDS = {name: i + 1 for i, name in enumerate(CATEGORIES)}


class CocoBuilder:
    """Accumulates images and annotations; ``image_id`` = frame index + 1."""

    def __init__(self, description: str) -> None:
        self.images: list[dict] = []
        self.annotations: list[dict] = []
        self.description = description

    def add(self, frame: Frame, file_name: str, image_id: int | None = None) -> int:
        """Add a frame's image and visible boxes; ``image_id`` defaults to frame index + 1. Returns the id."""
        image_id = frame.index + 1 if image_id is None else int(image_id)
        self.images.append(
            {
                "id": image_id,
                "file_name": file_name,
                "width": frame.camera.width,
                "height": frame.camera.height,
                "t": round(frame.t, 6),
                "regime": frame.regime.value,
                "ego_speed": round(frame.ego.speed, 4),
                "scenario": frame.scenario,
                "seed": frame.seed,
                "frame": frame.index,
            }
        )
        for obj in frame.objects:
            if obj.visible_box is None:
                continue
            x0, y0, x1, y1 = obj.visible_box
            self.annotations.append(
                {
                    "id": len(self.annotations) + 1,
                    "image_id": image_id,
                    "category_id": CATEGORY_IDS[obj.category],
                    "bbox": [x0, y0, x1 - x0, y1 - y0],
                    "area": float(obj.visible_pixels),
                    "iscrowd": int(obj.ignore),
                    "ignore": int(obj.ignore),
                    "track_id": obj.track_id,
                    "amodal_bbox": [round(v, 3) for v in obj.amodal_box],
                    "visible_fraction": round(obj.visible_fraction, 4),
                    "truncation": round(obj.truncation, 4),
                    "distance": round(obj.distance, 3),
                    "range_rate": round(obj.range_rate, 3),
                    "box3d": obj.box3d.to_record(),
                }
            )
        return image_id

    def to_dict(self) -> dict:
        """The COCO instances file as a dict: info, images, annotations and the vehicle categories."""
        return {
            "info": {"description": self.description, "version": "1.0"},
            "images": self.images,
            "annotations": self.annotations,
            "categories": [{"id": i, "name": n, "supercategory": "vehicle"} for n, i in CATEGORY_IDS.items()],
        }


def coco_results(image_id: int, dets: Detections) -> list[dict]:
    """COCO results entries (xywh [px], category, score) of one image's detections."""
    out = []
    for box, score, cid in zip(dets.boxes, dets.scores, dets.class_ids):
        x0, y0, x1, y1 = (float(v) for v in box)
        out.append(
            {
                "image_id": int(image_id),
                "category_id": CATEGORY_IDS[dets.class_names[int(cid)]],
                "bbox": [round(x0, 2), round(y0, 2), round(x1 - x0, 2), round(y1 - y0, 2)],
                "score": round(float(score), 5),
            }
        )
    return out


def yolo_lines(frame: Frame) -> list[str]:
    """YOLO-txt rows ``class cx cy w h`` (normalised) for the frame's non-ignored objects."""
    w, h = frame.camera.width, frame.camera.height
    rows = []
    for obj in frame.objects:
        if obj.ignore or obj.visible_box is None:
            continue
        x0, y0, x1, y1 = obj.visible_box
        rows.append(
            f"{CATEGORY_IDS[obj.category] - 1} {(x0 + x1) / 2 / w:.6f} {(y0 + y1) / 2 / h:.6f} {(x1 - x0) / w:.6f} "
            f"{(y1 - y0) / h:.6f}"
        )
    return rows
