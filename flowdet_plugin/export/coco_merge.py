"""Clips' COCO files merged into one dataset file: image ids offset, file names under each clip's folder."""

from __future__ import annotations


class CocoMerge:
    """``add(clip, coco)`` each clip's COCO dict in turn; ``to_dict(info)`` the merged dataset."""

    def __init__(self) -> None:
        self.images: list[dict] = []
        self.annotations: list[dict] = []
        self.categories: list[dict] | None = None

    def add(self, clip: str, coco: dict) -> None:
        """One clip's images (ids offset past those before, ``file_name`` under ``clip/``, ``clip`` named)
        and its annotations (renumbered from 1 across the dataset)."""
        offset = len(self.images)
        self.images += [
            {**image, "id": image["id"] + offset, "file_name": f"{clip}/{image['file_name']}", "clip": clip}
            for image in coco["images"]
        ]
        first = len(self.annotations) + 1
        self.annotations += [
            {**ann, "id": first + k, "image_id": ann["image_id"] + offset} for k, ann in enumerate(coco["annotations"])
        ]
        self.categories = coco["categories"]

    def to_dict(self, info: dict) -> dict:
        """The merged COCO dataset, ``info`` beside it."""
        return {"images": self.images, "annotations": self.annotations, "categories": self.categories, "info": info}
