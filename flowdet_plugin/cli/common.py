"""What every command's parser shares: the help formatter, help texts from config fields, seeds and flags."""

from __future__ import annotations

import argparse
from typing import get_args

from flowdet_plugin.runs.config import RunConfig
from flowdet_plugin.selection.action_sets import ACTION_SETS
from flowdet_plugin.selection.operating_point import Platform

PLATFORM_CHOICES = get_args(Platform)
OVERWRITE_HELP = "replace an earlier flowdet output in --out"
FILE_OVERWRITE_HELP = "replace an earlier file of flowdet's at --out (one whose metadata says flowdet wrote it)"
ACTION_SET_NAMES = tuple(ACTION_SETS)


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Help with each option's default appended where the text does not state one already."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (
            "default" in text
            or default in (None, False, argparse.SUPPRESS)
            or not action.option_strings
            or isinstance(action, argparse._HelpAction)
        ):
            return text
        shown = " ".join(map(str, default)) if isinstance(default, (list, tuple)) else default
        return f"{text} (default {shown})"


def _described(field: str, model=RunConfig, *, as_range: bool = False) -> str:
    """The help text of a config field (``RunConfig``'s unless ``model`` names another pydantic model): its
    description (one source for the config and the CLI), with the field's default where the description does
    not state one; ``as_range``: a default of consecutive integers shown as the option takes it, 'A:B'."""
    info = model.model_fields[field]
    if info.is_required():
        return info.description
    default = info.get_default(call_default_factory=True)
    shown = (
        default is not None and not isinstance(default, bool) and default != () and "default" not in info.description
    )
    return info.description + (f" (default {_shown(default, as_range=as_range)})" if shown else "")


def _shown(value, *, as_range: bool) -> str:
    """A default as the command line takes it: a list space-separated (``as_range``: consecutive integers 'A:B')."""
    if isinstance(value, (list, tuple)):
        if as_range and len(value) > 1 and list(value) == list(range(value[0], value[0] + len(value))):
            return f"{value[0]}:{value[-1] + 1}"
        return " ".join(map(str, value))
    return f"{value:g}" if isinstance(value, float) else str(value)


def _parse_seeds(text: str) -> list[int]:
    """'10000:10003' -> [10000, 10001, 10002]; '10000,10007' -> [10000, 10007]."""
    try:
        if ":" in text:
            lo, hi = (int(p) for p in text.split(":"))
            return list(range(lo, hi))
        return [int(p) for p in text.split(",") if p]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected 'A:B' or 'A,B,...' integers, got {text!r}") from None


def _given_fields(args: argparse.Namespace, model) -> dict:
    """The command-line values a user gave for ``model``'s fields (the rest keep their defaults)."""
    return {k: v for k, v in vars(args).items() if k in model.model_fields and v is not None}


def _one_process_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--one-process",
        dest="render_process",
        action="store_false",
        default=None,
        help="simulate and render in this process (default: a second process renders ahead; the outputs are the same)",
    )
