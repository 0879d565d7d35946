"""Forecasting results from their capture time to the time they are used (by flow inside each box, or a
tracker), on the consumer of the results, never on the detector's queue.

- ``box_motion``: each box's image motion per frame from a dense flow field;
- ``forecasters``: the flow and Kalman forecasters; ``consumer``: where forecasting runs, what it
  costs, and what each frame is answered with.
"""
