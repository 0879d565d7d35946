"""Perception in the loop: a driving function fed only by delayed detections, run on a scenario, judged
against its criteria.

- ``runner``: one closed-loop run (``run_closed_loop``); ``delayed``: results that arrive after
  queueing and processing; ``geometry``: range from a box by ground-plane geometry; ``lead``: the
  lead picked from the detections and tracked;
- ``function``: the function under test (``acc``: an IDM-style ACC; ``aeb``: FCW then braking);
- ``criteria``: pass/fail criteria on the trace; ``cases``: the cases a scenario test lists;
  ``junit``: their JUnit XML; ``plot``: closed_loop.png.
"""
