"""A suite run's results: its cases from the run records, ``suite.json``, ``junit.xml`` and what failed first.

``suite.json``: ``suite`` (name, protocol, function, ``functions``: label -> configuration), ``cases`` (one
record per case x function x perception x seed: ``name``, ``family``, ``cell``, ``params``, ``function`` (its
label), ``perception``, ``seed``, ``impact``, ``impact_speed_kmh``, ``speed_reduction_kmh``, ``min_ttc_s``,
``first_detection_m`` and the other measured values, ``end`` (impact, decided or time limit), ``outcome``
(avoided, mitigated, impact, undecided, function error or error), ``band``, ``points``, ``passed``,
``failed_first``, ``key``, ``time_s``, ``error`` (the run raised: its traceback), ``function_error`` (the
function under test raised or answered out of contract: its one-line reason))
and ``totals`` per function x perception condition (``protocols/scoring.totals``). A case without
``function`` (in a suite.json whose cases name none) is the reference's (``function_of``).

What failed first, for a case that is not green (or not passed) under a policy, from the same case under
the same function and the other conditions: ``controller`` when it fails with ground truth too, ``delay``
when it passes with ground truth but fails with the true boxes delayed as the policy's results were, and
``detection`` when it passes with both (what was detected, or when first, is what failed); ``perception``
(detection or delay) when it passes with ground truth and no delayed run of that policy is there. A
function error has none: its reason says what failed.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from flowdet_plugin.common.atomic import atomic_write_json, atomic_write_text
from flowdet_plugin.protocols.conditions import DELAYED
from flowdet_plugin.protocols.scoring import FUNCTION_ERROR, UNDECIDED, totals
from flowdet_plugin.selection.config import DEFAULT_POLICY
from flowdet_plugin.sweep.store import RunStore

DEFAULT_FUNCTION = "reference"  # the function of a case record that names none
SUITE_COMMAND = "test-scenarios suite"  # a suite's folder, never a scenario test's (``flowdet test-scenarios NAME``)
SUITE_JSON = "suite.json"
SUITE_MD = "suite.md"
JUNIT = "junit.xml"
VALUES = (  # what each case reports, in order (the JUnit properties)
    "end",
    "impact",
    "impact_speed_kmh",
    "speed_reduction_kmh",
    "min_ttc_s",
    "fcw_s",
    "fcw_ttc_s",
    "aeb_s",
    "aeb_ttc_s",
    "first_detection_s",
    "first_detection_m",
    "outcome",
    "band",
    "points",
    "passed",
    "tolerances_held",
)


def function_of(case: dict) -> str:
    """The label of the function a case record ran (``DEFAULT_FUNCTION`` for a record without one)."""
    return case.get("function") or DEFAULT_FUNCTION


def functions_of(cases: list[dict]) -> list[str]:
    """The labels of the functions the cases ran, in order of appearance."""
    return list(dict.fromkeys(function_of(c) for c in cases))


def function_reason(case: dict) -> str | None:
    """A function error's one-line reason (None for any other case)."""
    if case.get("outcome") != FUNCTION_ERROR:
        return None
    lines = str(case.get("function_error") or "").strip().splitlines()
    return lines[0] if lines else "the function failed (no reason recorded)"


def case_records(out: Path, keyed: list[tuple[str, dict]]) -> list[dict]:
    """One record per task that has run (ok or error), in task order; an error record holds its case's
    grid values (``params``, ``cell``) too, so every grid shows it."""
    store, cases = RunStore(out), []
    for key, params in keyed:
        rec = store.record(key)
        if rec is None:
            continue
        base = {
            "name": params["case"],
            "function": params.get("function") or DEFAULT_FUNCTION,
            "perception": params["perception"],
            "seed": params["seed"],
            "key": key,
        }
        if rec["status"] != "ok":
            case = params["spec"]["case"]
            error = rec["error"] + "\n" + rec.get("traceback", "")
            cases.append(
                {
                    **base,
                    "family": params["family"],
                    "cell": case["cell"],
                    "params": case["params"],
                    "error": error,
                    "function_error": None,
                    "band": None,
                    "points": 0.0,
                    "passed": False,
                    "outcome": "error",
                    "time_s": 0.0,
                }
            )
            continue
        result = {k: v for k, v in rec["result"].items() if k != "summary"}
        held = all(t["held"] for t in result["tolerances"].values())
        result.setdefault("function_error", None)
        cases.append({**result, **base, "tolerances_held": held, "time_s": rec["timing"]["task_s"], "error": None})
    _failed_first(cases)
    return cases


def _failed_first(cases: list[dict]) -> None:
    """Each case's ``failed_first``, from the same case (and seed) under the same function only."""
    by = {(c["name"], c["seed"], function_of(c), c["perception"]): c for c in cases}
    for c in cases:
        c["failed_first"] = None
        if (
            c["passed"]
            or c["error"]
            or c.get("outcome") == FUNCTION_ERROR
            or c["perception"] in ("ground_truth", "none")
            or c["perception"].startswith(DELAYED)
        ):
            continue
        same = (c["name"], c["seed"], function_of(c))
        truth = by.get((*same, "ground_truth"))
        delayed = by.get((*same, f"{DELAYED}:{c['perception']}")) or (
            by.get((*same, DELAYED)) if c["perception"] == DEFAULT_POLICY else None
        )
        if truth is None or truth["error"]:
            continue
        if not truth["passed"]:
            c["failed_first"] = "controller"
        elif delayed is None or delayed["error"]:
            c["failed_first"] = "perception"  # no delayed run of its own to tell detection from delay
        else:
            c["failed_first"] = "delay" if not delayed["passed"] else "detection"


def write_suite_json(out: Path, suite: dict, cases: list[dict], *, timing: dict) -> dict:
    """Writes ``suite.json`` into ``out`` atomically: the suite, its cases, the totals and the timing; returns it."""
    data = {"suite": suite, "cases": cases, "totals": totals(cases), "timing": timing}
    atomic_write_json(Path(out) / SUITE_JSON, data)
    return data


def settings(suite: dict) -> dict[str, str]:
    """The options every run shared and the selection, as the command line names them (``--fps``: ``20.0``, or
    ``default``), from ``suite.json``'s ``suite``: what suite.md, JUnit and the page all state."""
    options, selection = suite.get("options") or {}, suite.get("selection") or {}
    return {
        **{f"--{k}": "default" if v is None else str(v) for k, v in options.items()},
        "--cases": " ".join(selection.get("cases") or []) or "every case",
        "--function": " ".join(selection.get("functions") or []) or "the suite's",
        "--detector": suite.get("detector") or "ours",
        **({"--detector-cost": suite["detector_cost"]} if suite.get("detector") else {}),
        "--perception": " ".join(selection.get("perceptions") or []),
        "--seed": " ".join(map(str, selection.get("seeds") or [])) or "the suite's",
    }


def junit_xml(suite: dict, cases: list[dict]) -> str:
    """One testsuite per function x family x perception condition, one testcase per case (and seed): failed
    when not passed (undecided and function errors included: a function error's message is its reason), an
    error when the run raised; the function and every measured value a property, and the run's options and
    case filter the properties of each testsuite. Where more than one function ran, the testsuite's name and
    each testcase's classname hold the function's label (``flowdet.SUITE.FUNCTION.FAMILY``); with one, they hold
    none (``flowdet.SUITE.FAMILY``), so a CI's test ids stay the same whichever function runs."""
    suite_name = suite["name"]
    root = ET.Element("testsuites", name=f"flowdet {suite_name}")
    named = len(functions_of(cases)) > 1
    groups = dict.fromkeys((function_of(c), c["family"], c["perception"]) for c in cases)
    for function, family, perception in groups:
        mine = [c for c in cases if (function_of(c), c["family"], c["perception"]) == (function, family, perception)]
        within = f"{function}.{family}" if named else family
        node = ET.SubElement(
            root,
            "testsuite",
            name=f"{suite_name}.{within}[{perception}]",
            tests=str(len(mine)),
            failures=str(sum(1 for c in mine if not c["error"] and not c["passed"])),
            errors=str(sum(1 for c in mine if c["error"])),
            skipped="0",
            time=f"{sum(c['time_s'] for c in mine):.2f}",
        )
        properties = ET.SubElement(node, "properties")
        shared = {
            **{flag.removeprefix("--"): value for flag, value in settings(suite).items()},
            "filtered": str(bool(suite.get("filtered"))).lower(),
            "suite_sha256": str(suite.get("sha256")),
        }
        for key, value in shared.items():
            ET.SubElement(properties, "property", name=key, value=value)
        for c in mine:
            seed = "" if c["seed"] is None else f",seed={c['seed']}"
            case = ET.SubElement(
                node,
                "testcase",
                classname=f"flowdet.{suite_name}.{within}",
                name=f"{c['name']}[{perception}{seed}]",
                time=f"{c['time_s']:.2f}",
            )
            props = ET.SubElement(case, "properties")
            ET.SubElement(props, "property", name="function", value=function)
            for key in VALUES:
                if key in c:
                    ET.SubElement(props, "property", name=key, value="not measured" if c[key] is None else str(c[key]))
            reason = function_reason(c)
            if c["error"]:
                ET.SubElement(case, "error", message=c["error"].splitlines()[0][:200]).text = c["error"]
            elif reason is not None:
                text = f"function error ({function}): {reason}; points {c['points']}"
                ET.SubElement(case, "failure", message=reason, type="function error").text = text
            elif not c["passed"]:
                why = (
                    f"band {c['band']}, impact at {c['impact_speed_kmh']} km/h"
                    if c["impact"]
                    else f"undecided: the time limit came at {c['end_s']:g} s before the outcome"
                    if c["outcome"] == UNDECIDED
                    else f"band {c['band']}"
                )
                first = f"; failed first: {c['failed_first']}" if c.get("failed_first") else ""
                ET.SubElement(case, "failure", message=f"{why}{first}").text = f"points {c['points']}{first}"
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"


def write_junit(out: Path, suite: dict, cases: list[dict]) -> None:
    """Writes the suite's ``junit.xml`` into ``out`` atomically (``suite``: suite.json's ``suite``)."""
    atomic_write_text(Path(out) / JUNIT, junit_xml(suite, cases))
