"""What assembles a run of the perception loop on frames, and a comparison of policies on one recording.

- ``run``: ``RunConfig`` and ``run_scenario`` (``flowdet run``), ``summary_lines`` for the terminal.
- ``compare``: ``CompareConfig``, ``compare_policies`` and ``write_comparison`` (``flowdet compare``).
"""
