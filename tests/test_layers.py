"""The import graph (docs/design.md §2): no cycles, and no module imports from a layer above its own.

Layers, lowest first: ``scenarios`` and the shared records (``flowdet_plugin.types``, ``common/``);
``renderers``; scoring; the models (``detectors/``, ``flow/``, ``hybrid/``) and ``selection/``
(numbers only); frame sources (``sources/``), ``perception/`` and ``export/``; recordings replayed
and scored (``replays/``); then what assembles them (training, runs, the gymnasium envs, closed loop,
experiments, sweeps, the CLI). ``scenarios`` and ``renderers`` import nothing of ``flowdet_plugin``
but its ground floor, ``types``; the package root holds only ``cli`` and ``types``. Every import
counts, at module level or inside a function.
"""

from __future__ import annotations

import argparse
import ast
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("flowdet_plugin", "scenarios", "renderers")

# what each group may import besides itself (prefix match on module names)
ALLOWED = {
    "scenarios": ("flowdet_plugin.types",),
    "flowdet_plugin.types": (),
    "flowdet_plugin.common": (),
    "renderers": ("flowdet_plugin.types", "scenarios"),
    "flowdet_plugin.scoring": ("flowdet_plugin.types", "flowdet_plugin.common", "scenarios"),
    "flowdet_plugin.selection": ("flowdet_plugin.types", "flowdet_plugin.common"),
    "flowdet_plugin.detectors": ("flowdet_plugin.types", "flowdet_plugin.common", "flowdet_plugin.scoring"),
    "flowdet_plugin.flow": ("flowdet_plugin.types",),
    "flowdet_plugin.hybrid": ("flowdet_plugin.types", "flowdet_plugin.detectors", "flowdet_plugin.flow"),
    "flowdet_plugin.forecast": ("flowdet_plugin.types", "flowdet_plugin.scoring", "flowdet_plugin.flow"),
    "flowdet_plugin.perception": (
        "flowdet_plugin.types",
        "flowdet_plugin.common",
        "flowdet_plugin.detectors",
        "flowdet_plugin.flow",
        "flowdet_plugin.hybrid",
        "flowdet_plugin.selection",
        "flowdet_plugin.scoring",
        "flowdet_plugin.forecast",
    ),
    "flowdet_plugin.sources": ("flowdet_plugin.types", "flowdet_plugin.common", "renderers", "scenarios"),
    "flowdet_plugin.export": ("flowdet_plugin.types", "flowdet_plugin.common", "flowdet_plugin.scoring", "scenarios"),
    "flowdet_plugin.replays": (
        "flowdet_plugin.types",
        "flowdet_plugin.common",
        "flowdet_plugin.scoring",
        "flowdet_plugin.selection",
        "flowdet_plugin.forecast",
        "flowdet_plugin.perception",
        "flowdet_plugin.sources",
        "scenarios",
    ),
}
ROOT_MODULES = {"__init__", "types"}  # the rest of flowdet_plugin, the CLI (cli/) included, lives in packages
EXPERIMENTS_USERS = ("flowdet_plugin.experiments", "flowdet_plugin.cli")


def modules() -> dict[str, Path]:
    found = {}
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
            found[name.removesuffix(".__init__")] = path
    return found


def import_graph() -> dict[str, set[str]]:
    """Module -> the modules of ours it imports (``from pkg import mod`` counts as ``pkg.mod``)."""
    mods = modules()

    def ours(name: str) -> str | None:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    graph = {}
    for name, path in mods.items():
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                deps |= {ours(f"{node.module}.{a.name}") or ours(node.module) for a in node.names}
            elif isinstance(node, ast.Import):
                deps |= {ours(a.name) for a in node.names}
        graph[name] = {d for d in deps if d and d != name}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan), excluding a package and its own modules."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in graph:
        if v not in index:
            visit(v)
    return out


def _group(name: str) -> str | None:
    for group in sorted(ALLOWED, key=len, reverse=True):
        if name == group or name.startswith(group + "."):
            return group
    return None


def test_no_import_cycles():
    graph = import_graph()
    no_packages = {
        m: {d for d in deps if not m.startswith(d + ".")} for m, deps in graph.items()
    }  # a module importing its package's __init__
    assert cycles(no_packages) == []


def test_no_module_imports_from_a_layer_above_it():
    wrong = []
    for module, deps in import_graph().items():
        group = _group(module)
        for dep in deps:
            if (
                group is not None
                and _group(dep) != group
                and not any(dep == a or dep.startswith(a + ".") for a in ALLOWED[group])
            ):
                wrong.append(f"{module} -> {dep}")
            if dep.startswith("flowdet_plugin.experiments") and not module.startswith(EXPERIMENTS_USERS):
                wrong.append(f"{module} -> {dep} (experiments/ is the top)")
    assert wrong == []


def test_importing_renderers_or_scenarios_loads_no_gymnasium_and_registers_nothing():
    code = (
        "import sys, renderers, scenarios, scenarios.catalogue, scenarios.spec, flowdet_plugin.types\n"
        "print(sorted(m for m in ('gymnasium', 'torch', 'highway_env', 'flowdet_plugin.envs') if m in sys.modules))"
    )
    out = (
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
        .stdout.strip()
        .splitlines()[-1]
    )
    assert out == "[]"


def test_the_package_root_holds_only_the_cli_and_the_shared_records():
    root = {p.stem for p in (ROOT / "flowdet_plugin").glob("*.py")}
    assert root == ROOT_MODULES, (
        f"modules at the package root besides {sorted(ROOT_MODULES)}: {sorted(root - ROOT_MODULES)}"
    )


def test_the_shared_records_load_no_other_flowdet_module():
    code = (
        "import sys, flowdet_plugin.types\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('flowdet_plugin', 'scenarios', 'renderers')))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert done.stdout.strip().splitlines()[-1] == "['flowdet_plugin', 'flowdet_plugin.types']"


def test_no_source_file_of_the_packages_is_ignored_by_git():
    """A package file that .gitignore matches would be missing from every clone (a pattern such as
    `runs/` also matches `flowdet_plugin/runs/`)."""
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    files = [
        str(p.relative_to(ROOT))
        for pkg in PACKAGES
        for p in (ROOT / pkg).rglob("*")
        if p.suffix in {".py", ".yaml", ".j2"}
    ]
    done = subprocess.run(["git", "check-ignore", "--no-index", *files], cwd=ROOT, capture_output=True, text=True)
    assert done.stdout.split() == [], f"ignored by .gitignore: {done.stdout.split()}"


def test_every_package_docstring_names_each_of_its_modules():
    """A package's docstring is its table of contents: each module of the package is named in it."""
    unnamed = []
    for init in sorted(
        [
            *(ROOT / "flowdet_plugin").glob("*/__init__.py"),
            ROOT / "scenarios/__init__.py",
            ROOT / "renderers/__init__.py",
        ]
    ):
        doc = ast.get_docstring(ast.parse(init.read_text())) or ""
        named = set(re.findall(r"\w+", doc))
        unnamed += [
            f"{init.parent.name}.{p.stem}"
            for p in sorted(init.parent.glob("*.py"))
            if p.stem != "__init__" and p.stem not in named
        ]
    assert unnamed == []


def test_the_command_line_docstring_names_every_command():
    from flowdet_plugin import cli

    commands = next(a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction)).choices
    assert [c for c in commands if f"``{c}``" not in cli.__doc__] == []
