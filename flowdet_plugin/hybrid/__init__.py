"""Hybrid: ODN whose per-cell confidence threshold is lowered where optical flow shows motion.

- ``flow_map``: the paper's Algorithm 1, dense flow -> one threshold map per grid;
- ``detector``: ``HybridDetector``, ODN + an OFEN + the flow-map processing.
"""
