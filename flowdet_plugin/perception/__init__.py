"""Runs the chosen action on a frame (ODN or Hybrid) above the numbers-only selection layer.

- ``step``: ``PerceptionStep``, per frame: ask the selection loop, run the action, charge its cost;
- ``recording``: every action run once on every frame (what replays read);
- ``calibrate``: the ``model`` latency profile; ``competing_load``: a real load sharing the cores;
- ``detector_costs``: a user's detector's cost per action against ours, timed on the same frames.
"""
