"""Scores against exact ground truth: matching, COCO mAP, the paper's counts, timely and streaming scores.

- ``matching``: greedy detection-to-ground-truth matching of one frame; ``subsets``: distance,
  visibility and KITTI bands; ``counts``: the paper's Table 5 counts;
- ``coco_format``: COCO export of frames; ``coco_map``: mAP through faster-coco-eval;
- ``timely``: a result scored against the world when it is available; ``streaming``: sAP;
- ``records``: a frame's record of a run; ``run_summary``: a run's summary from its records.
"""
