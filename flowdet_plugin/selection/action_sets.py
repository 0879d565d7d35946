"""Action sets by name: what a run chooses among (``--actions NAME``).

- ``paper``: the paper's pair, ODN (tiny at 480x288) and Hybrid (ODN whose cell thresholds flow lowers).
- ``sizes``: ODN at four input sizes, 320x192 to 800x480 (same weights: the network is fully
  convolutional). They differ in what they see (a far vehicle has 2.5x the pixels at 800x480 as at
  320x192) and in when (latency grows with the pixels).
- ``full``: ``sizes`` plus Hybrid and the ``complex`` detector.

``with_detector`` puts a user's detector in place of ODN's network (``tiny``) in every action that runs it (the
sizes, ``odn``, ``hybrid``); each keeps its name, size, threshold, service and calibrated yields; ``complex``
stays ours.

Every plain detector serves ODN's b = w2 frames per cycle and a flow action Hybrid's w1 (Eq. 7), so an
action's queue load a/b grows with its cycle time alone. Each action needs a cost in the latency
profile (``selection/latency.py``, calibrated by ``benchmarks/bench_latency_profile.py``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Literal

from flowdet_plugin.selection.config import CALIBRATED, ODN_SERVICE, PAPER_INPUT_SIZE, Action, paper_actions

SIZES = {"odn_320": (320, 192), "odn": PAPER_INPUT_SIZE, "odn_640": (640, 384), "odn_800": (800, 480)}


def size_actions() -> list[Action]:
    """ODN (tiny) at 320x192, 480x288 (the paper pair's), 640x384 (as trained) and 800x480."""
    return [
        Action(name=name, detector="tiny", input_size=size, service=ODN_SERVICE, **CALIBRATED[name])
        for name, size in SIZES.items()
    ]


def full_actions() -> list[Action]:
    """The sizes, Hybrid (tiny at 480x288 with DIS fast) and complex at 800x480 (as trained)."""
    return [
        *size_actions(),
        paper_actions()[1],
        Action(name="complex", detector="complex", service=ODN_SERVICE, **CALIBRATED["complex"]),
    ]


ActionSetName = Literal["paper", "sizes", "full"]
ACTION_SETS: dict[str, Callable[[], list[Action]]] = {
    "paper": paper_actions,
    "sizes": size_actions,
    "full": full_actions,
}
DEFAULT_ACTION_SET: ActionSetName = "paper"  # of `flowdet run`, the closed loop and the wrappers
ODN_NETWORK = "tiny"  # the network the ODN and Hybrid actions run: what a user's detector replaces


def action_set(name: str) -> list[Action]:
    """The actions of a named set (a clear error naming the choices otherwise)."""
    if name not in ACTION_SETS:
        raise ValueError(f"actions: unknown set {name!r}; choose from {', '.join(ACTION_SETS)}")
    return ACTION_SETS[name]()


def with_detector(actions: Sequence[Action], detector: str) -> list[Action]:
    """``actions`` with ``detector`` (a user's detector reference) in place of ODN's network wherever it runs; the
    other fields as they were (an action of another network, ``complex``, unchanged)."""
    return [a.model_copy(update={"detector": detector}) if a.detector == ODN_NETWORK else a for a in actions]
