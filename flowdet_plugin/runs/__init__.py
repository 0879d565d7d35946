"""What assembles a run of the perception loop on frames, and a comparison of policies on one recording.

- ``config``: ``PerceptionConfig`` (what both read), ``RunConfig`` and ``CompareConfig``;
- ``run``: ``run_scenario`` (``flowdet run``), ``summary_lines`` for the terminal;
- ``compare``: ``compare_policies`` and ``write_comparison`` (``flowdet compare``);
- ``user_detector``: ``detector_setup``, a user's detector in place of ODN's network, its latency calibrated
  at first use and cached.
"""
