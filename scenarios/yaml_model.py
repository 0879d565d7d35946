"""YAML text -> a validated pydantic model, with errors that name the source and the field."""

from __future__ import annotations

from pathlib import Path
from typing import TypeVar

import yaml
from pydantic import BaseModel, ValidationError

Model = TypeVar("Model", bound=BaseModel)


def read_yaml_text(path: Path, kind: str, error: type[Exception]) -> str:
    """The text of the YAML file ``path``, read as UTF-8; ``error`` names ``kind`` and the file where it is not."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{kind} {path}: not UTF-8 text (byte {exc.start}: {exc.reason})") from None


def parse_yaml_model(
    text: str, source: str, model: type[Model], *, kind: str, error: type[Exception], context: dict | None = None
) -> Model:
    """``model`` validated from YAML ``text`` (``yaml.safe_load``); ``error`` names ``kind`` and ``source``.

    ``context`` reaches the model's validators (e.g. the folder that relative paths are taken from).
    """
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise error(f"invalid YAML in {kind} {source}: {exc}") from None
    if not isinstance(data, dict):
        raise error(f"{kind} {source} must be a YAML mapping, got {type(data).__name__}")
    try:
        return model.model_validate(data, context=context)
    except ValidationError as err:
        lines = [f"invalid {kind} {source}:"]
        for e in err.errors():
            where = ".".join(str(part) for part in e["loc"]) or "(top level)"
            msg = "unknown field (check its spelling)" if e["type"] == "extra_forbidden" else e["msg"]
            lines.append(f"  {where}: {msg}")
        raise error("\n".join(lines)) from None
