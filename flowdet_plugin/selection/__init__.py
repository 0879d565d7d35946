"""Stabilised model selection (the paper's Algorithm 2, docs/design.md §4.2): the compute queue, run-time
estimates of each action's cost and performance, and the selectors that choose per frame."""
