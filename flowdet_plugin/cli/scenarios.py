"""``flowdet scenarios``: the scenario catalogue and the protocol suites."""

from __future__ import annotations

import argparse

from flowdet_plugin.protocols.cases import expand
from flowdet_plugin.protocols.suite import load_suite, suite_names
from scenarios.catalogue import catalogue_names, load_scenario


def _cmd_scenarios(args: argparse.Namespace) -> int:
    for name in catalogue_names():
        spec = load_scenario(name)
        c = spec.camera
        print(
            f"{name:16s} {spec.env_id:14s} {spec.duration:5.0f} s  {c.width}x{c.height}@{c.fps:g}fps  "
            f"{spec.description.strip()}"
        )
    print("\nsuites (flowdet test-scenarios SUITE):")
    for name in suite_names():
        suite = load_suite(name)
        families = ", ".join(f.name for f in suite.families)
        print(f"{name:16s} {len(expand(suite)):3d} cases  {families}  ({suite.protocol})")
    return 0


def _add_scenarios(sub) -> None:
    """``flowdet scenarios``."""
    sub.add_parser("scenarios", help="list the scenario catalogue").set_defaults(func=_cmd_scenarios)
