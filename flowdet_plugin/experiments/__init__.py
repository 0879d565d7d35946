"""The paper's evaluation and the project's studies from ground truth, on held-out seeds:
``flowdet experiment NAME...`` (``registry.py``: each experiment's config and run, by name).

- ``shadow``: every system (ODN, Hybrid per OFEN and variant, and docs/design.md §4.1's controls) on
  the same held-out frames; ``scores`` and ``hybrid_tables``: Tables 3 and 5, flow error, motion
  separation; ``latency``: Table 4 and Fig. 3 (ODN, complex ODN and Hybrid timed);
- ``vsweep``: the selection replayed over V; ``stress`` (traffic density) and its ``soak``;
- ``streaming``: both schedulers at several frame rates against the timely ceiling; ``forecasting``:
  each action's results forecast by flow or a tracker; ``switching``: action sets x rules x
  forecasters against the best fixed action and the ceiling;
- ``config``: the shared settings (``ClipRef``, ``HybridExperimentConfig``); ``parallel``: one task per
  clip on a local process pool.
"""
