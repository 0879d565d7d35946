"""Fixtures the tests share; plain helpers are in helpers.py."""

from __future__ import annotations

import pytest
from helpers import RIG, straight_road

from renderers import make_renderer
from scenarios.catalogue import load_scenario


@pytest.fixture
def renderer():
    r = make_renderer("tiny", straight_road(), RIG)
    yield r
    r.close()


@pytest.fixture
def small_spec():
    """stop_and_go at 160x96 (fast), same dynamics."""

    def make(name="stop_and_go", camera=None, **over):
        return load_scenario(name).with_overrides(camera={"width": 160, "height": 96, **(camera or {})}, **over)

    return make
