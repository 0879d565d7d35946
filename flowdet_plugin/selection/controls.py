"""Same-threshold controls (docs/design.md §4): ODN alone at a lowered uniform threshold, to test whether a policy's
gain comes from where flow lowers the threshold or only from lowering it.

- ``odn_uniform``: ODN at c_th / (1 + e), what the paper's flow map gives a static cell.
- ``odn_same_mean``: ODN at the mean cell threshold a ``lyapunov`` run applied on the same clip
  (the run supplies the number: ``PerceptionStep.mean_threshold``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from flowdet_plugin.selection.config import Action, SelectionConfig

DEFAULT_C_TH = 0.5  # the confidence threshold of `flowdet run` and the closed loop
CONTROLS = ("odn_uniform", "odn_same_mean")
V_CONTROLS = ("odn_same_mean",)  # the controls whose threshold a ``lyapunov`` run at V sets
UNIFORM_C_TH = DEFAULT_C_TH / (1.0 + math.e)


def odn_action(actions: Sequence[Action], c_th: float) -> Action:
    """The set's ODN (the action named ``odn``, else the first without flow), run at ``c_th``."""
    plain = [a for a in actions if a.name == "odn"] or [a for a in actions if a.ofen is None]
    if not plain:
        raise ValueError("controls: the selection has no action without flow (no ODN to run alone)")
    return plain[0].model_copy(update={"c_th": c_th})


def odn_at(selection: SelectionConfig, c_th: float) -> SelectionConfig:
    """``selection`` reduced to its ODN (``odn_action``), run at ``c_th``."""
    return selection.model_copy(update={"actions": [odn_action(selection.actions, c_th)]})
