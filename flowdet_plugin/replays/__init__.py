"""Every action on every frame once, then any policy replayed on that recording and scored: what
``flowdet compare``, the experiments and the calibration benchmarks share.

- ``recording``: ``record_clip`` (a render) and ``record_frames`` (any labelled frames): each
  action's outcome per frame and the clip's COCO ground truth.
- ``scoring``: ``replay_records`` (a policy's decisions and frame records), ``score_replay`` (its
  timely scores and sAP through the consumer), ``outcome_tables`` (costs and matches per frame and
  action), ``ceiling_of`` (the timely ceiling), ``score_policies`` (all of it for many policies).
"""
