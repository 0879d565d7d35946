"""Which driving function a run puts in the loop, and how it is built: the reference, a user's class or an FMU.

A suite YAML's ``function:`` (and ``--function``) is one of

- the reference function's parameters (``acc`` / ``aeb`` / ``tracker``: ``closedloop/reference.py``);
- ``{class: "path/to/file.py:MyAeb", params: {...}}`` or ``{class: "package.module:MyAeb", ...}``: a user's class
  (``closedloop/contract.py``), built with no arguments, its ``params`` given to ``reset``;
- ``{fmu: path/to/aeb.fmu, inputs: {...}, outputs: {...}, ...}``: an FMU run through fmpy (``closedloop/fmu.py``).

``resolve_function`` fixes what runs: it finds the file (relative to the file that names it, or the working
directory on the command line) and records the SHA-256 of the code (the .py file, the module's source file,
or the FMU's bytes) in the configuration, a file by its name only, so the code is part of every run key and
its folder is not: the location travels beside, out of the key (``task['locations']``). ``make_function``
builds it where the run happens and refuses a file whose bytes changed since.
"""

from __future__ import annotations

import importlib
import importlib.util
import re
import sys
from pathlib import Path
from typing import Annotated, Any, Union

import yaml
from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag, TypeAdapter, ValidationError

from flowdet_plugin.closedloop.contract import LEVELS, Level
from flowdet_plugin.closedloop.reference import ReferenceConfig, ReferenceFunction
from flowdet_plugin.common.file_digest import file_digest

CLASS_PATTERN = r"^[^:]+:[A-Za-z_][A-Za-z0-9_]*$"


class ClassFunctionConfig(BaseModel):
    """A user's driving-function class: ``FILE.py:Class`` or ``package.module:Class``, and its parameters."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True, serialize_by_alias=True)
    class_: str = Field(..., alias="class", pattern=CLASS_PATTERN, description="FILE.py:Class or package.module:Class")
    params: dict[str, Any] = Field(default_factory=dict, description="given to reset(spec) as spec.params")
    sha256: str | None = Field(None, description="the code's digest, set when the function is resolved")

    @property
    def label(self) -> str:
        return self.class_.rsplit(":", 1)[1]


class FmuFunctionConfig(BaseModel):
    """An FMU (FMI 2.0 / 3.0 co-simulation) and how its variables map onto the contract (``closedloop/fmu.py``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    fmu: str = Field(..., min_length=1, description="the .fmu file")
    inputs: dict[str, str] = Field(..., min_length=1, description="FMU input variable -> what feeds it")
    outputs: dict[str, str] = Field(..., min_length=1, description="acceleration, fcw, braking -> FMU output variable")
    level: Level = "tracks"
    params: dict[str, float | int | bool | str] = Field(default_factory=dict, description="FMU start values")
    sha256: str | None = Field(None, description="the FMU's digest, set when the function is resolved")

    @property
    def label(self) -> str:
        return Path(self.fmu).stem


def _kind(value: Any) -> str:
    if isinstance(value, dict):
        return "class" if "class" in value or "class_" in value else "fmu" if "fmu" in value else "reference"
    return {ClassFunctionConfig: "class", FmuFunctionConfig: "fmu"}.get(type(value), "reference")


FunctionConfig = Annotated[
    Union[
        Annotated[ReferenceConfig, Tag("reference")],
        Annotated[ClassFunctionConfig, Tag("class")],
        Annotated[FmuFunctionConfig, Tag("fmu")],
    ],
    Discriminator(_kind),
]


FUNCTION = TypeAdapter(FunctionConfig)


def function_from_ref(value: str, *, where: str, own: str | None = None) -> tuple[Any, str | None]:
    """A function named on the command line or in a sweep spec, resolved (``resolve_function``): ``FILE.py:Class``,
    ``package.module:Class`` (no parameters; a file from the working directory) or a ``FILE.yaml`` holding one
    ``function:`` mapping (a class with its params, an FMU with its variables, the reference's settings; a file
    in it is taken from the YAML's folder). ``own``: the name of the caller's own function, for the error."""
    if value.endswith((".yaml", ".yml")):
        path = Path(value)
        if not path.is_file():
            raise ValueError(f"{where}: no such file")
        try:
            data = yaml.safe_load(path.read_text(encoding="utf-8"))
            config = FUNCTION.validate_python(data.get("function", data) if isinstance(data, dict) else data)
        except (yaml.YAMLError, UnicodeDecodeError) as err:
            raise ValueError(f"{where}: not YAML ({' '.join(str(err).split())})") from None
        except ValidationError as err:
            first = err.errors()[0]
            at = ".".join(str(p) for p in first["loc"])
            raise ValueError(f"{where}: {at}: {first['msg']}") from None
        return resolve_function(config, base=path.resolve().parent, where=where)
    if re.match(CLASS_PATTERN, value):
        return resolve_function(ClassFunctionConfig(class_=value), base=Path.cwd(), where=where)
    first = f"{own} (its own), " if own else ""
    raise ValueError(
        f"{where}: choose {first}FILE.py:Class, package.module:Class or a FILE.yaml with a function mapping"
    )


def function_label(config: ReferenceConfig | ClassFunctionConfig | FmuFunctionConfig) -> str:
    """The function's name in tables: ``reference``, the class's name, or the FMU's file name without suffix."""
    return "reference" if isinstance(config, ReferenceConfig) else config.label


def _module_file(module: str, where: str) -> Path:
    spec = importlib.util.find_spec(module)
    if spec is None or spec.origin is None or not spec.origin.endswith(".py"):
        raise ValueError(f"{where}: no Python module {module!r} on the path")
    return Path(spec.origin)


def resolve_function(config, *, base: Path, where: str) -> tuple[Any, str | None]:
    """The configuration with its code's SHA-256 set, and where its file lies (None: the reference); ``base``:
    the folder a relative path is taken from; ``where``: what names it, for errors (a file, an option)."""
    if isinstance(config, ReferenceConfig):
        return config, None
    if isinstance(config, ClassFunctionConfig):
        source, name = config.class_.rsplit(":", 1)
        if source.endswith(".py"):
            path = (base / source).resolve()
            if not path.is_file():
                raise ValueError(f"{where}: class {config.class_}: no file {path}")
        else:
            path = _module_file(source, where)
        located = str(path) if source.endswith(".py") else None
        # in the key: the file's name and bytes, not its folder (the location travels beside)
        spelled = f"{path.name}:{name}" if located else config.class_
        config = config.model_copy(update={"sha256": file_digest(path), "class_": spelled})
        _load_class(config, located, where=where)  # the class exists and keeps the contract, checked now
        return config, located
    path = (base / config.fmu).resolve()
    if not path.is_file() or path.suffix != ".fmu":
        raise ValueError(f"{where}: fmu {config.fmu}: no .fmu file at {path}")
    return config.model_copy(update={"sha256": file_digest(path), "fmu": path.name}), str(path)


def _load_class(config: ClassFunctionConfig, location: str | None, *, where: str):
    source, name = config.class_.rsplit(":", 1)
    if location is None:
        module = importlib.import_module(source)
    else:
        module_name = f"flowdet_user_function_{config.sha256[:16]}"
        module = sys.modules.get(module_name)
        if module is None:
            spec = importlib.util.spec_from_file_location(module_name, location)
            module = importlib.util.module_from_spec(spec)
            try:
                spec.loader.exec_module(module)
            except Exception as err:  # noqa: BLE001  (a user's file: any failure is its own)
                raise ValueError(f"{where}: {location}: importing it raised {type(err).__name__}: {err}") from None
            sys.modules[module_name] = module
    cls = getattr(module, name, None)
    if not isinstance(cls, type):
        raise ValueError(f"{where}: class {config.class_}: no class {name} in {location or source}")
    missing = [m for m in ("reset", "step") if not callable(getattr(cls, m, None))]
    if missing:
        raise ValueError(f"{where}: class {config.class_}: no {' or '.join(missing)} method (docs/functions.md)")
    level = getattr(cls, "level", "tracks")
    if level not in LEVELS:
        raise ValueError(f"{where}: class {config.class_}: level {level!r}; choose {' or '.join(LEVELS)}")
    return cls


def make_function(config, location: str | None):
    """A fresh instance of the function, and its level. The file must still have the bytes it was resolved with."""
    if isinstance(config, ReferenceConfig):
        return ReferenceFunction(config), "tracks"
    if config.sha256 is None:
        raise ValueError("function: not resolved (resolve_function) before it is built")
    if isinstance(config, ClassFunctionConfig):
        source = config.class_.rsplit(":", 1)[0]
        path = Path(location) if location is not None else _module_file(source, "function")
        _unchanged(path, config.sha256)
        cls = _load_class(config, location, where="function")
        return cls(), getattr(cls, "level", "tracks")
    from flowdet_plugin.closedloop.fmu import FmuFunction

    _unchanged(Path(location), config.sha256)
    return FmuFunction(config, location), config.level


def _unchanged(path: Path, digest: str) -> None:
    if not path.is_file() or file_digest(path) != digest:
        raise ValueError(f"function: {path} changed since the run began (its SHA-256 no longer matches): run it again")


def function_params(config) -> dict:
    """What ``reset`` gets as ``spec.params``: a class's or FMU's parameters, the reference's whole settings."""
    return config.model_dump(mode="json") if isinstance(config, ReferenceConfig) else dict(config.params)
