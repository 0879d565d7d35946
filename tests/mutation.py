"""Mutation check: do the tests notice a wrong line? ``make mutation`` (or ``python tests/mutation.py``).

For each module of ``TARGETS`` every mutant of the kinds below is listed from the module's AST, a
seeded sample is drawn (``--sample`` per module, ``--seed``), and each mutant runs against the tests
that cover that module: a test that fails (or a run past the time limit) *kills* it. A mutant no
test notices *survives* and is printed with its line, so a test can be written for it.

Mutant kinds (one change at a time): a binary / augmented operator swapped (``+ -``, ``* /``,
``** *``, ``// /``, ``% *``), a comparison turned (``< <=``, ``> >=``, ``== !=``, ``in`` / ``not in``,
``is`` / ``is not``), ``and`` / ``or`` swapped, ``not`` dropped, a number changed (n -> n + 1, x ->
2x for floats, 0 -> 1), ``True`` / ``False`` flipped, a ``return`` value replaced by ``None``, a
``raise`` replaced by ``pass``.

Each mutant runs in a fork of a process that imported the heavy libraries once (torch, OpenCV,
pybullet, highway-env), with the mutated module put in place of the original before any test
imports it: about a second plus the covering tests' own time per mutant. ``EQUIVALENT`` names the
mutants that cannot change behaviour (each with its reason); they are left out of the sample.
This is not part of ``.ci/run``: it takes minutes.
"""

from __future__ import annotations

import argparse
import ast
import importlib.abc
import importlib.util
import json
import os
import random
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Target:
    """A module to mutate; its tests are the quick ones (not ``slow``) of its package's test folder
    (``flowdet_plugin.selection.queue`` -> ``tests/selection/``, ``scenarios.spec`` -> ``tests/scenarios/``)
    and of any folder in ``also``."""

    module: str  # dotted name
    also: tuple[str, ...] = ()  # further test folders (relative to tests/) whose tests cover it
    functions: tuple[str, ...] = ()  # only these (qualified) functions; empty = the whole module

    @property
    def folders(self) -> tuple[str, ...]:
        """The test folders, relative to the repository."""
        parts = self.module.split(".")
        package = parts[1] if parts[0] == "flowdet_plugin" else parts[0]
        return tuple(f"tests/{name}" for name in dict.fromkeys((package, *self.also)))

    @property
    def tests(self) -> tuple[str, ...]:
        """The pytest arguments: the folders' quick tests."""
        return (*self.folders, "-m", "not slow")


TARGETS = (
    Target("flowdet_plugin.hybrid.flow_map"),
    Target("flowdet_plugin.selection.selectors"),
    Target("flowdet_plugin.selection.scene_motion"),
    Target("flowdet_plugin.selection.queue"),
    Target("flowdet_plugin.scoring.matching", also=("detectors",)),
    Target("flowdet_plugin.detectors.dense"),
    Target("flowdet_plugin.scoring.timely"),
    Target("flowdet_plugin.common.frame_time", also=("scoring",)),
    Target("flowdet_plugin.selection.schedulers", also=("scoring",)),
    Target("flowdet_plugin.selection.timely_ceiling"),
    Target("flowdet_plugin.forecast.box_motion"),
    Target("flowdet_plugin.forecast.forecasters"),
    Target("flowdet_plugin.forecast.consumer"),
    Target("flowdet_plugin.scoring.streaming"),
    Target("flowdet_plugin.scoring.subsets"),
    Target("scenarios.fast_road"),
    Target("scenarios.spec"),
)

# Mutants that cannot change what the code does, by name (see ``Mutant.name``), each with why.
_RESHAPE = "numpy reads any negative size in reshape(-1, 4) as 'the rest': reshape(-2, 4) is the same"
EQUIVALENT: dict[str, str] = {
    **{
        f"scenarios.fast_road:{name}": "the pre-check only drops pairs; it keeps more (a larger margin, reach or "
        "travel) or drops only pairs at exactly its threshold, which highway-env's own test (strictly greater than "
        "a threshold below it) drops too; every pair kept is checked by highway-env"
        for name in (
            "<module>:constant:1e-06->2e-06#1",
            "FastRoad.step:binop:Div->Mult#1",
            "FastRoad.step:binop:Mult->Div#1",
            "FastRoad.step:compare:0:LtE->Lt#1",
        )
    },
    **{f"flowdet_plugin.scoring.matching:match_frame:constant:1->2#{n}": _RESHAPE for n in (2, 3, 4, 5)},
    **{f"flowdet_plugin.scoring.matching:frame_boxes:constant:1->2#{n}": _RESHAPE for n in (1, 2)},
    "flowdet_plugin.detectors.dense:Candidates.gather:constant:1->2#1": _RESHAPE,
    "flowdet_plugin.forecast.box_motion:box_motion:constant:1->2#1": _RESHAPE,
    "flowdet_plugin.selection.scene_motion:SceneMotion.observe:constant:1->2#1": _RESHAPE,
    **{
        f"flowdet_plugin.forecast.consumer:score_with_consumer:constant:0->1#{n}": "every image of a clip has one "
        "size and every detection one list of class names (the second reads the same as the first), and the "
        "(0, 0) size of a clip with no images is never read: no image, no output to move"
        for n in (1, 2, 3, 4, 5)
    },
    **{f"flowdet_plugin.forecast.forecasters:KalmanForecaster.update:constant:1->2#{n}": _RESHAPE for n in (1, 2)},
    "flowdet_plugin.selection.selectors:Selector.estimates_of:constant:0.0->1.0#1": "the base estimates read no "
    "backlog (only the timely rules' horizon does, and they override it)",
    "flowdet_plugin.forecast.forecasters:KalmanForecaster.forecast:constant:1->2#1": _RESHAPE,
    "flowdet_plugin.scoring.matching:iou_matrix:constant:1e-09->2e-09#1": "a guard against a zero union; it is 0 "
    "only when the intersection is, and 0 / eps = 0 for any eps",
    "flowdet_plugin.scoring.matching:iou_matrix:boolop:Or->And#1": "with one side empty the vectorised IoU is the "
    "same (0, n) or (n, 0) array of zeros the shortcut returns",
    "flowdet_plugin.detectors.dense:nms:constant:1.0->2.0#1": "the margin added to the box span; any positive one "
    "keeps classes apart",
    "flowdet_plugin.detectors.dense:nms:binop:Add->Sub#2": "shifting each class's boxes the other way separates "
    "them just as well",
    "flowdet_plugin.detectors.dense:nms:constant:2.0->4.0#1": "any class offset of at least 2 x the box span keeps "
    "classes apart",
    "flowdet_plugin.detectors.dense:nms:constant:1->2#2": "shifted[best : best + 2] adds a row that [0] never reads",
    "flowdet_plugin.scoring.matching:match_frame:constant:1.0->2.0#1": "marks a taken box below any IoU (-1 -> -2)",
    **{
        f"flowdet_plugin.selection.scene_motion:pair_rates:compare:0:Gt->GtE#{n}": "a zero-size box kept past the "
        "guard divides by zero, so its distance and size ratios are inf or nan and the plausibility gate drops it"
        for n in (1, 2, 3, 4)
    },
    "flowdet_plugin.common.frame_time:<module>:constant:1e-09->2e-09#1": "a float-noise tolerance on frame and "
    "availability times (timely and streaming pairing); any value far below a frame interval picks the same frames",
    "flowdet_plugin.hybrid.flow_map:_normalisation:constant:1.0->2.0#2": "the span of a flat field, whose deviations "
    "are all 0: 0 / 1 = 0 / 2",
    "flowdet_plugin.hybrid.flow_map:resize_clamped:constant:False->True#1": "astype(copy=True) only copies",
    "flowdet_plugin.hybrid.flow_map:threshold_maps:constant:80.0->160.0#1": "an overflow guard: exp(80) and exp(160) "
    "both drive 2 c_th / (1 + exp) below the floor it is clamped to",
    **{
        f"flowdet_plugin.selection.timely_ceiling:{name}": "widens the range of backlog bins the dynamic program "
        "covers (or a clip at its end that never binds); bins beyond what a schedule can reach hold no real state, "
        "so the bound and the schedule stay the same"
        for name in (
            "_state_limits:constant:1->2#1",
            "_state_limits:binop:Sub->Add#1",
            "_state_limits:constant:0.0->1.0#1",
            "_roll_out:binop:Sub->Add#1",
            "_roll_out:constant:1->2#4",
            "timely_ceiling:constant:2->3#1",
            "timely_ceiling:constant:1->2#4",
            "timely_ceiling:constant:1->2#5",
            "timely_ceiling:binop:Sub->Add#3",
            "timely_ceiling:binop:Sub->Add#4",
            "timely_ceiling:constant:1->2#6",
            "timely_ceiling:constant:1->2#7",
        )
    },
    **{
        f"flowdet_plugin.selection.timely_ceiling:timely_ceiling:{name}": "the guard for a lag within 1e-9 s of a "
        "frame (the scheduler skips it): the interval relaxation already reaches the skipped bin from below unless "
        "the lag sits within that noise of its interval's top, which no clip of finite frame times can be built to hit"
        for name in (
            "compare:0:GtE->Gt#1",
            "binop:Sub->Add#6",
            "constant:1->2#9",
            "binop:Add->Sub#13",
            "constant:0->1#3",
        )
    },
    "flowdet_plugin.selection.timely_ceiling:timely_ceiling:compare:0:Lt->LtE#1": "no bin starts exactly at "
    "1 - 1e-12 frames (bins start at multiples of a width that divides 1)",
    "flowdet_plugin.selection.timely_ceiling:timely_ceiling:constant:1e-12->2e-12#1": "no bin starts within 1e-11 "
    "of a frame (bins start at multiples of a width that divides 1)",
    "flowdet_plugin.selection.queue:ComputeQueue.update:compare:0:Gt->GtE#1": "at backlog == capacity both drop 0 "
    "frames and keep the backlog at the capacity",
}

SWAP_BINOP = {
    ast.Add: ast.Sub,
    ast.Sub: ast.Add,
    ast.Mult: ast.Div,
    ast.Div: ast.Mult,
    ast.Pow: ast.Mult,
    ast.FloorDiv: ast.Div,
    ast.Mod: ast.Mult,
}
SWAP_CMP = {
    ast.Lt: ast.LtE,
    ast.LtE: ast.Lt,
    ast.Gt: ast.GtE,
    ast.GtE: ast.Gt,
    ast.Eq: ast.NotEq,
    ast.NotEq: ast.Eq,
    ast.In: ast.NotIn,
    ast.NotIn: ast.In,
    ast.Is: ast.IsNot,
    ast.IsNot: ast.Is,
}
SWAP_BOOL = {ast.And: ast.Or, ast.Or: ast.And}


@dataclass(frozen=True)
class Mutant:
    module: str
    index: int  # the n-th mutable site of the module, in AST walk order
    line: int
    scope: str  # the enclosing function or class (qualified), or <module>
    kind: str
    detail: str
    occurrence: int  # among the sites of this scope with the same kind and detail, in order

    @property
    def name(self) -> str:
        """Stable under reformatting and moved lines: module, scope, change and its occurrence."""
        return f"{self.module}:{self.scope}:{self.kind}:{self.detail}#{self.occurrence}"


def _scopes(tree: ast.Module) -> dict[int, str]:
    """id(node) -> qualified name of the innermost function or class around it."""
    out: dict[int, str] = {}

    def visit(node: ast.AST, scope: str) -> None:
        for child in ast.iter_child_nodes(node):
            inner = scope
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                inner = child.name if scope == "<module>" else f"{scope}.{child.name}"
            out[id(child)] = (
                inner if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) else scope
            )
            visit(child, inner)

    visit(tree, "<module>")
    return out


def _docstring_nodes(tree: ast.AST) -> set[int]:
    ids = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and node.body:
            first = node.body[0]
            if (
                isinstance(first, ast.Expr)
                and isinstance(first.value, ast.Constant)
                and isinstance(first.value.value, str)
            ):
                ids.add(id(first.value))
    return ids


def _in_functions(tree: ast.Module, functions: tuple[str, ...]) -> set[int]:
    """ids of every node inside the named functions (all nodes when ``functions`` is empty)."""
    if not functions:
        return {id(n) for n in ast.walk(tree)}
    keep = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name in functions:
            keep |= {id(n) for n in ast.walk(node)}
    return keep


def _sites(tree: ast.Module, functions: tuple[str, ...]):
    """(node, kind, detail, apply) for every mutable site; ``apply()`` mutates ``node`` in place."""
    skip, keep = _docstring_nodes(tree), _in_functions(tree, functions)
    annotations = {
        id(n)
        for node in ast.walk(tree)
        for field in ("annotation", "returns")
        for n in ast.walk(getattr(node, field, None) or ast.Pass())
    }
    for node in ast.walk(tree):
        if id(node) not in keep or id(node) in skip or id(node) in annotations:
            continue
        if isinstance(node, (ast.BinOp, ast.AugAssign)) and type(node.op) in SWAP_BINOP:
            new = SWAP_BINOP[type(node.op)]
            yield (
                node,
                "binop",
                f"{type(node.op).__name__}->{new.__name__}",
                lambda n=node, new=new: setattr(n, "op", new()),
            )
        elif isinstance(node, ast.Compare):
            for i, op in enumerate(node.ops):
                if type(op) in SWAP_CMP:
                    new = SWAP_CMP[type(op)]
                    yield (
                        node,
                        "compare",
                        f"{i}:{type(op).__name__}->{new.__name__}",
                        lambda n=node, i=i, new=new: n.ops.__setitem__(i, new()),
                    )
        elif isinstance(node, ast.BoolOp):
            new = SWAP_BOOL[type(node.op)]
            yield (
                node,
                "boolop",
                f"{type(node.op).__name__}->{new.__name__}",
                lambda n=node, new=new: setattr(n, "op", new()),
            )
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
            yield node, "not", "dropped", lambda n=node: setattr(n, "op", ast.UAdd())
        elif isinstance(node, ast.Constant) and type(node.value) in (int, float, bool):
            v = node.value
            if isinstance(v, bool):
                new_value = not v
            elif isinstance(v, int):
                new_value = v + 1
            else:
                new_value = 1.0 if v == 0 else v * 2
            yield node, "constant", f"{v!r}->{new_value!r}", lambda n=node, nv=new_value: setattr(n, "value", nv)
        elif (
            isinstance(node, ast.Return)
            and node.value is not None
            and not (isinstance(node.value, ast.Constant) and node.value.value is None)
        ):
            yield node, "return", "None", lambda n=node: setattr(n, "value", ast.Constant(None))
        elif isinstance(node, ast.Raise):
            yield node, "raise", "pass", lambda n=node: n.__class__ is ast.Raise and _to_pass(n)


def _to_pass(node: ast.Raise) -> None:
    node.__class__ = ast.Pass
    for field in ("exc", "cause"):
        if hasattr(node, field):
            delattr(node, field)


def source_of(module: str) -> Path:
    return ROOT / (module.replace(".", "/") + ".py")


def mutants_of(target: Target) -> list[Mutant]:
    tree = ast.parse(source_of(target.module).read_text())
    scopes, seen, out = _scopes(tree), {}, []
    for i, (node, kind, detail, _) in enumerate(_sites(tree, target.functions)):
        scope = scopes.get(id(node), "<module>")
        n = seen[(scope, kind, detail)] = seen.get((scope, kind, detail), 0) + 1
        out.append(Mutant(target.module, i, node.lineno, scope, kind, detail, n))
    return out


class _Plus(ast.NodeTransformer):
    def visit_UnaryOp(self, node: ast.UnaryOp):
        self.generic_visit(node)
        return node.operand if isinstance(node.op, ast.UAdd) and getattr(node, "_mutated", False) else node


def mutated_code(target: Target, mutant: Mutant):
    tree = ast.parse(source_of(target.module).read_text())
    for i, (node, kind, detail, apply) in enumerate(_sites(tree, target.functions)):
        if i == mutant.index:
            assert (node.lineno, kind, detail) == (mutant.line, mutant.kind, mutant.detail), (
                "the module changed under the run"
            )
            apply()
            node._mutated = True
            break
    tree = ast.fix_missing_locations(_Plus().visit(tree))
    return compile(tree, str(source_of(target.module)), "exec")


class _MutantFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Serves the mutated code for one module name; everything else imports as usual."""

    def __init__(self, name: str, code) -> None:
        self.name, self.code = name, code

    def find_spec(self, fullname, path, target=None):
        if fullname != self.name:
            return None
        return importlib.util.spec_from_loader(fullname, self, origin=str(source_of(fullname)))

    def create_module(self, spec):
        return None

    def exec_module(self, module) -> None:
        module.__file__ = str(source_of(self.name))
        exec(self.code, module.__dict__)


def _run_tests_in_fork(
    tests: tuple[str, ...], code=None, name: str | None = None, timeout_s: float = 600.0
) -> tuple[str, float]:
    """'passed', 'failed' or 'timeout' for ``tests`` (with ``name`` replaced by ``code``) and the seconds taken."""
    start = time.monotonic()
    pid = os.fork()
    if pid == 0:  # the child: install the mutant, run pytest quietly, report by exit status
        try:
            if code is not None:
                sys.meta_path.insert(0, _MutantFinder(name, code))
            import pytest

            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1)
            os.dup2(devnull, 2)
            rc = pytest.main(["-q", "-x", "-p", "no:cacheprovider", "-W", "ignore", *tests])
        except BaseException:  # noqa: BLE001  (a mutant that breaks the import is killed)
            rc = 99
        os._exit(int(rc))
    end = start + timeout_s
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return ("passed" if os.waitstatus_to_exitcode(status) == 0 else "failed"), time.monotonic() - start
        if time.monotonic() > end:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            return "timeout", time.monotonic() - start
        time.sleep(0.02)


def preload() -> None:
    """Import the heavy third-party libraries once, before any fork (nothing of ours: it must import mutated)."""
    import cv2  # noqa: F401
    import gymnasium  # noqa: F401
    import highway_env  # noqa: F401
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot  # noqa: F401
    import numpy  # noqa: F401
    import pybullet  # noqa: F401
    import pydantic  # noqa: F401
    import pytest  # noqa: F401
    import torch

    torch.set_num_threads(1)


def check_equivalents(targets) -> None:
    """Every name in EQUIVALENT must still be a mutant (a moved line makes it stale: fix its name)."""
    names = {m.name for t in targets for m in mutants_of(t)}
    stale = sorted(set(EQUIVALENT) - names)
    if stale:
        raise SystemExit("EQUIVALENT names no mutant any more (the code moved): " + ", ".join(stale))


def run(targets, sample: int, seed: int, only: str | None) -> dict:
    check_equivalents(targets)
    os.chdir(ROOT)
    sys.path.insert(0, str(ROOT))
    preload()
    report = {"seed": seed, "sample": sample, "modules": {}}
    for target in targets:
        if only and only not in target.module:
            continue
        baseline, base_s = _run_tests_in_fork(target.tests)
        if baseline != "passed":
            raise SystemExit(
                f"{target.module}: its tests fail without a mutant ({', '.join(target.tests)}); fix them first"
            )
        population = [m for m in mutants_of(target) if m.name not in EQUIVALENT]
        chosen = sorted(
            random.Random(f"{seed}:{target.module}").sample(population, min(sample, len(population))),
            key=lambda m: m.index,
        )
        killed, survivors = 0, []
        for i, mutant in enumerate(chosen):
            outcome, _ = _run_tests_in_fork(
                target.tests, mutated_code(target, mutant), target.module, timeout_s=5 * base_s + 30
            )
            killed += outcome != "passed"
            if outcome == "passed":
                survivors.append(mutant)
            print(
                f"\r{target.module}: {i + 1}/{len(chosen)} mutants, {killed} killed",
                end="",
                file=sys.stderr,
                flush=True,
            )
        print(file=sys.stderr)
        lines = source_of(target.module).read_text().splitlines()
        report["modules"][target.module] = {
            "population": len(population),
            "tried": len(chosen),
            "killed": killed,
            "score": round(killed / max(1, len(chosen)), 3),
            "tests_s": round(base_s, 1),
            "survivors": [{"name": m.name, "source": lines[m.line - 1].strip()} for m in survivors],
        }
    return report


def markdown(report: dict) -> str:
    rows = [
        f"Mutation check: `python tests/mutation.py --sample {report['sample']} --seed {report['seed']}`",
        "",
        "| module | mutants (all) | tried | killed | score |",
        "|---|---|---|---|---|",
    ]
    for name, m in report["modules"].items():
        rows.append(f"| `{name}` | {m['population']} | {m['tried']} | {m['killed']} | {100 * m['score']:.0f}% |")
    for name, m in report["modules"].items():
        if m["survivors"]:
            rows += ["", f"Survivors in `{name}`:", ""] + [f"- `{s['name']}`: `{s['source']}`" for s in m["survivors"]]
    if EQUIVALENT:
        rows += ["", "Excluded as equivalent:", ""] + [f"- `{k}`: {v}" for k, v in EQUIVALENT.items()]
    return "\n".join(rows) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sample", type=int, default=40, help="mutants per module (default 40)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sample (a new seed is a fresh sample)")
    parser.add_argument("--module", help="only the modules whose name contains this")
    parser.add_argument("--list", action="store_true", help="list every mutant of the targets and exit")
    parser.add_argument("--out", default="runs/mutation", help="folder for mutation.json and mutation.md")
    args = parser.parse_args()
    if args.list:
        for target in TARGETS:
            for m in mutants_of(target):
                print(m.name)
        return 0
    report = run(TARGETS, args.sample, args.seed, args.module)
    out = ROOT / args.out
    out.mkdir(parents=True, exist_ok=True)
    (out / "mutation.json").write_text(json.dumps(report, indent=2))
    (out / "mutation.md").write_text(markdown(report))
    print(markdown(report))
    return 0 if all(m["score"] >= 0.9 for m in report["modules"].values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
