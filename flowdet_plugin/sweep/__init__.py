"""Sweeps: scenarios x seeds x policies x ... run locally (process pool) or on Ray, resumable.

- ``spec``: the sweep YAML; ``keys``: content keys (a stored run is reused only when nothing it
  depends on changed); ``store``: results on disk; ``tasks``: one run in a worker;
- ``backends``: local or Ray; ``reaper``: the local Ray's processes end with the driver;
- ``runner``: ``run_sweep``, every run then the aggregate; ``aggregate``: means and 95 % intervals.
"""
