"""The paper's evaluation from ground truth: ``flowdet experiment table3|table4|table5|fig3``.

``shadow`` runs every system (ODN, Hybrid per OFEN and variant, and docs/design.md §4.1's controls) on
the same held-out frames; ``hybrid_tables`` scores them (Tables 3 and 5, flow error, motion
separation); ``latency`` times ODN, complex ODN and Hybrid (Table 4, Fig. 3).
"""
