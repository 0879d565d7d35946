"""JUnit XML for scenario tests: one testsuite per scenario, one testcase per (policy, seed).

A case fails when any criterion fails (the failure lists them); a run that raised is an error; a
case with a criterion that was not measured, and none failed, is skipped (the reasons are its
message): it has not passed. Every measured value is a property of its case, so CI dashboards
show them ("not measured" where there is none).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from flowdet_plugin.closedloop.cases import case_outcome
from flowdet_plugin.closedloop.criteria import record_outcome, skip_reasons
from flowdet_plugin.common.atomic import atomic_write_text

JUNIT = "junit.xml"


def junit_xml(cases: list[dict]) -> str:
    """``cases``: dicts with scenario, name, time_s, results (criterion records) and error (str | None)."""
    root = ET.Element("testsuites", name="flowdet test-scenarios")
    for scenario in sorted({c["scenario"] for c in cases}):
        mine = [c for c in cases if c["scenario"] == scenario]
        outcomes = [case_outcome(c) for c in mine]
        suite = ET.SubElement(
            root,
            "testsuite",
            name=scenario,
            tests=str(len(mine)),
            failures=str(outcomes.count("failed")),
            errors=str(outcomes.count("error")),
            skipped=str(outcomes.count("skipped")),
            time=f"{sum(c['time_s'] for c in mine):.2f}",
        )
        for c, result in zip(mine, outcomes):
            _testcase(suite, c, result)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"


def _testcase(suite: ET.Element, c: dict, result: str) -> None:
    """One case: its measured values as properties, then its error, failure or skipped element."""
    scenario = c["scenario"]
    case = ET.SubElement(suite, "testcase", classname=f"flowdet.{scenario}", name=c["name"], time=f"{c['time_s']:.2f}")
    props = ET.SubElement(case, "properties")
    for r in c["results"]:
        ET.SubElement(
            props, "property", name=r["name"], value="not measured" if r["value"] is None else str(r["value"])
        )
    if result == "error":
        ET.SubElement(case, "error", message=c["error"].splitlines()[0][:200]).text = c["error"]
    elif result == "failed":
        bad = [r for r in c["results"] if record_outcome(r) == "failed"]
        text = "\n".join(f"{r['name']}: {r['value']} (limit {r['limit']})" for r in bad)
        ET.SubElement(case, "failure", message=f"{len(bad)} criteria failed").text = text
    elif result == "skipped":
        ET.SubElement(case, "skipped", message="not measured: " + skip_reasons(c["results"]))


def write_junit(path: Path, cases: list[dict]) -> None:
    """Writes the cases' JUnit XML to ``path`` atomically."""
    atomic_write_text(path, junit_xml(cases))
