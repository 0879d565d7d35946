"""JUnit XML for scenario tests: one testsuite per scenario, one testcase per (policy, seed).

A case fails when any criterion fails (the failure lists them); a run that raised is an error.
Every measured value is a property of its case, so CI dashboards show them.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from flowdet_plugin.common.atomic import atomic_write_text


def junit_xml(cases: list[dict]) -> str:
    """``cases``: dicts with scenario, name, time_s, results (criterion records) and error (str | None)."""
    root = ET.Element("testsuites", name="flowdet test-scenarios")
    for scenario in sorted({c["scenario"] for c in cases}):
        mine = [c for c in cases if c["scenario"] == scenario]
        failed = sum(1 for c in mine if c["error"] is None and not all(r["passed"] for r in c["results"]))
        errors = sum(1 for c in mine if c["error"] is not None)
        suite = ET.SubElement(
            root,
            "testsuite",
            name=scenario,
            tests=str(len(mine)),
            failures=str(failed),
            errors=str(errors),
            time=f"{sum(c['time_s'] for c in mine):.2f}",
        )
        for c in mine:
            case = ET.SubElement(
                suite, "testcase", classname=f"flowdet.{scenario}", name=c["name"], time=f"{c['time_s']:.2f}"
            )
            props = ET.SubElement(case, "properties")
            for r in c["results"]:
                ET.SubElement(props, "property", name=r["name"], value=str(r["value"]))
            if c["error"] is not None:
                ET.SubElement(case, "error", message=c["error"].splitlines()[0][:200]).text = c["error"]
            else:
                bad = [r for r in c["results"] if not r["passed"]]
                if bad:
                    text = "\n".join(f"{r['name']}: {r['value']} (limit {r['limit']})" for r in bad)
                    ET.SubElement(case, "failure", message=f"{len(bad)} criteria failed").text = text
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"


def write_junit(path: Path, cases: list[dict]) -> None:
    atomic_write_text(path, junit_xml(cases))
