"""Perception in the loop: a driving function fed only by delayed detections, run on a scenario, judged
against its criteria.

- ``runner``: one closed-loop run (``run_closed_loop``); ``delayed``: results that arrive after
  queueing and processing; ``geometry``: range from a box by ground-plane geometry; ``measurements``: a
  box as the function sees it (its position and standard deviation);
- ``contract``: what a driving function is given and returns; ``functions``: which one runs (the
  reference, a user's class or an FMU: ``fmu``) and how it is built; ``host``: the function in the loop;
- ``reference``: the reference ACC / AEB; ``tracking``: its Kalman tracker; ``kinematics``: time to
  collision and required deceleration; ``actuator``: the ego's brake / drive actuator;
- ``criteria``: pass/fail criteria on the trace; ``cases``: the cases a scenario test lists;
  ``junit``: their JUnit XML; ``plot``: closed_loop.png.
"""
