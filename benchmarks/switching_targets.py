"""The switching targets, from the folders the commands wrote: protocol suites and the switching experiment.

Suites (``flowdet test-scenarios SUITE --actions sizes --perception ... --out DIR``, each DIR's
suite.json): every condition's points summed over the suites; the best fixed action (a perception
that is an action of the set), the best switching rule, ``ground_truth_delayed`` under it; the
rule's gain over the best fixed action (target >= +10 % relative), the share of the gap to
``ground_truth_delayed`` it closes (target >= half) and its cells more than one band worse than the
best fixed action's (target none).

Switching (``flowdet experiment switching ... --out DIR``, DIR/switching.json): per compute profile
under ``fifo``, sAP50 (the consumer's ``--forecast``) of the best fixed action and of each set's rules,
with the largest backlog; targets: under ``bursty`` the best rule >= the best fixed action + 0.02
with Q max <= 20, under ``steady`` within 0.005 of it.

    python benchmarks/switching_targets.py --suite runs/aeb_sizes runs/acc_sizes --switching runs/switching_compute
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from flowdet_plugin.protocols.scoring import BANDS
from flowdet_plugin.selection.action_sets import action_set
from flowdet_plugin.selection.registry import SELECTORS

BAND_INDEX = {name: i for i, (name, _) in enumerate(BANDS)}
DELAYED = "ground_truth_delayed"


def suite_targets(folders: list[Path], actions: str = "sizes") -> list[str]:
    cases = [{**c, "suite": str(f)} for f in folders for c in json.loads((f / "suite.json").read_text())["cases"]]
    points: dict[str, float] = {}
    counts: dict[str, int] = {}
    for c in cases:
        points[c["perception"]] = points.get(c["perception"], 0.0) + (c["points"] or 0.0)
        counts[c["perception"]] = counts.get(c["perception"], 0) + 1
    fixed = {p: v for p, v in points.items() if p in {a.name for a in action_set(actions)}}
    rules = {p: v for p, v in points.items() if p in SELECTORS}
    best_fixed, best_rule = max(fixed, key=fixed.get), max(rules, key=rules.get)
    delayed_name = next((n for n in (f"{DELAYED}:{best_rule}", DELAYED) if n in points), None)
    band = {(c["suite"], c["name"], c["perception"]): c["band"] for c in cases}

    def steps_worse(suite: str, name: str) -> int:
        mine, theirs = band[suite, name, best_rule], band.get((suite, name, best_fixed))
        return BAND_INDEX[mine] - BAND_INDEX[theirs] if mine and theirs else 0

    worse = sorted(f"{n} ({Path(s).name})" for s, n, p in band if p == best_rule and steps_worse(s, n) > 1)
    lines = ["| condition | points |", "|---|---|"] + [f"| {p} | {v:g} / {counts[p]} |" for p, v in points.items()]
    gain = rules[best_rule] / fixed[best_fixed] - 1.0
    lines += [
        "",
        f"Best fixed action {best_fixed} {fixed[best_fixed]:g}; best rule {best_rule} {rules[best_rule]:g} "
        f"({gain:+.1%}, target >= +10 %).",
    ]
    if delayed_name is not None:  # on the cases it ran
        ran = {(c["suite"], c["name"]) for c in cases if c["perception"] == delayed_name}
        on = {
            p: sum(c["points"] or 0.0 for c in cases if c["perception"] == p and (c["suite"], c["name"]) in ran)
            for p in (best_fixed, best_rule, delayed_name)
        }
        gap = on[delayed_name] - on[best_fixed]
        closed = f"closes {(on[best_rule] - on[best_fixed]) / gap:.0%} of the gap" if gap else "no gap to close"
        lines.append(
            f"On the {len(ran)} cases {delayed_name} ran: {best_fixed} {on[best_fixed]:g}, {best_rule} "
            f"{on[best_rule]:g}, {delayed_name} {on[delayed_name]:g}; the rule {closed} (target >= 50 %)."
        )
    lines.append(f"Cells more than one band worse than {best_fixed}: {', '.join(worse) or 'none'}.")
    return lines


def switching_targets(folder: Path, forecast: str) -> list[str]:
    pooled = json.loads((folder / "switching.json").read_text())["pooled"]
    lines = [
        "| compute | best fixed (sAP50, Q max) | best rule (sAP50, Q max) | margin | target |",
        "|---|---|---|---|---|",
    ]
    for key, entry in pooled.items():
        scheduler, compute = key.split(", ")
        actions = {n: m for n, m in entry["fixed"].items() if n != "odn_uniform"}
        sap = {n: m["forecast"][forecast]["overall"]["sAP50"] for n, m in actions.items()}
        best = max(sap, key=sap.get)
        rules = {f"{rule} ({set_name})": m for set_name, s in entry["sets"].items() for rule, m in s["rules"].items()}
        rule_sap = {n: m["forecast"][forecast]["overall"]["sAP50"] for n, m in rules.items()}
        top = max(rule_sap, key=rule_sap.get)
        margin = rule_sap[top] - sap[best]
        if compute == "bursty":
            target = f">= +0.02 with Q max <= 20: {'met' if margin >= 0.02 and rules[top]['Q_max'] <= 20 else 'missed'}"
        elif compute == "steady":
            target = f"within 0.005: {'met' if margin >= -0.005 else 'missed'}"
        else:
            target = "-"
        lines.append(
            f"| {compute} ({scheduler}) | {best} {sap[best]:.3f}, {actions[best]['Q_max']:.1f} | "
            f"{top} {rule_sap[top]:.3f}, {rules[top]['Q_max']:.1f} | {margin:+.3f} | {target} |"
        )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", nargs="+", type=Path, default=[], help="suite folders (their points are summed)")
    parser.add_argument("--switching", type=Path, help="a switching experiment's folder")
    parser.add_argument("--forecast", default="flow", choices=("none", "flow", "kalman"))
    parser.add_argument("--actions", default="sizes", help="the suites' action set")
    args = parser.parse_args()
    if args.suite:
        print("\n".join(suite_targets(args.suite, args.actions)))
    if args.switching:
        print("\n".join(["", *switching_targets(args.switching, args.forecast)]))


if __name__ == "__main__":
    main()
