"""The scenario catalogue: YAML files shipped as package data, validated into ScenarioSpec."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from scenarios.spec import ScenarioSpec
from scenarios.yaml_model import parse_yaml_model, read_yaml_text


class ScenarioError(ValueError):
    """A scenario could not be found or is invalid; the message names the file and field."""


def catalogue_names() -> list[str]:
    """Names of the scenarios shipped with the package, sorted."""
    folder = resources.files("scenarios") / "catalogue"
    return sorted(p.name[: -len(".yaml")] for p in folder.iterdir() if p.name.endswith(".yaml"))


def parse_scenario(text: str, source: str) -> ScenarioSpec:
    """Validate YAML ``text``; ``source`` names it in error messages."""
    return parse_yaml_model(text, source, ScenarioSpec, kind="scenario", error=ScenarioError)


def load_scenario(name_or_path: str | Path) -> ScenarioSpec:
    """Load a catalogue scenario by name, or a user's YAML file by path."""
    text_name = str(name_or_path)
    path = Path(text_name)
    if text_name.endswith((".yaml", ".yml")) or path.is_file():
        if not path.is_file():
            raise ScenarioError(f"scenario file not found: {path}")
        return parse_scenario(read_yaml_text(path, "scenario", ScenarioError), str(path))
    names = catalogue_names()
    if text_name not in names:
        raise ScenarioError(
            f"unknown scenario {text_name!r}; the catalogue has: {', '.join(names)} (or pass a .yaml path)"
        )
    resource = resources.files("scenarios") / "catalogue" / f"{text_name}.yaml"
    return parse_scenario(resource.read_text(encoding="utf-8"), f"{text_name} (catalogue)")
