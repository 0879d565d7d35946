"""Stabilised model selection (the paper's Algorithm 2, docs/design.md §4.2): the compute queue, run-time
estimates of each action's cost and performance, and the selectors that choose per frame.

- ``config``: the actions and drift-plus-penalty weights; ``action_sets``: sets by name; ``controls``:
  the same-threshold controls; ``operating_point``: each action's load at the camera's rate;
- ``queue``: Eq. 6-8; ``schedulers``: which frames run and when results are out; ``latency``:
  measured or modelled costs; ``estimates``: run-time estimates; ``scene_motion``: image motion from
  results; ``function_value``: what a detection is worth to the driving function;
- ``selectors``: the rules; ``reinforce``: the REINFORCE policy; ``registry``: selectors by name;
- ``loop``: ``decide`` then ``charge``; ``replay``: any policy on recorded outcomes;
- ``offline_optimum`` and ``timely_ceiling``: the most any schedule reaches (controls and ceilings).
"""
