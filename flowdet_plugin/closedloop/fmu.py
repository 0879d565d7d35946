"""A driving function in an FMU (FMI 2.0 / 3.0 co-simulation), run through fmpy behind the contract.

``FmuFunction(config, location)`` opens the .fmu at ``location`` (``functions.FmuFunctionConfig``: which FMU
variable each contract quantity feeds, and back) and checks the mapping against its modelDescription.xml at
once: every bad entry is a one-line ValueError naming the entry, the variable and the file. It keeps the
contract: ``reset(spec)`` starts a fresh FMU instance (start values from ``params``), ``step(t, ego, objects)``
sets the inputs, advances the FMU one communication step to ``t`` and reads the outputs as a ``Command``.

What feeds an FMU input (``inputs: {FMU variable: source}``):

- ``t``: the sim time [s];
- ``ego.<field>``: an ``EgoMotion`` field (speed, acceleration, yaw_rate, lane, set_speed, length, width);
- ``objects.count``: how many objects the function is given this tick;
- ``objects[N].<path>``: the N-th object, nearest first by ``position.x`` (ties by id); ``<path>`` is
  ``existence_probability``, ``measurement_time``, ``id``, ``position.x|y|z``, ``position_std.x|y|z``,
  ``velocity.*``, ``velocity_std.*``, ``acceleration.*``, ``acceleration_std.*``, ``dimension.length|width|height``
  or ``valid`` (1 when object N exists, else 0). A missing object's fields, and a field that is None (a
  detection's velocity, its length), feed 0.

A Real (Float64 / Float32) input gets the number, an Integer (Int* / UInt* / Enumeration) input the number
rounded, a Boolean input whether it is > 0.5. Outputs (``outputs: {contract output: FMU variable}``):
``acceleration`` (a Real; required) [m/s^2], ``fcw`` and ``braking`` (a Boolean, or a Real / Integer read as
> 0.5). ``contract.as_command`` judges the request (finite, within bounds), not this module.

The FMU is extracted once per instance into its own temporary folder, nowhere else; ``close()`` (or leaving a
``with`` block, or the instance being collected) frees the FMU and removes the folder. An instance a call
of which returned Fatal is not freed (FMI forbids any further call; with pythonfmu one crashes the interpreter):
it stays in memory until the process ends, with a warning.
"""

from __future__ import annotations

import logging
import math
import os
import re
import shutil
import sys
import tempfile
import weakref
import zipfile
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Callable

from fmpy import extract, platform, platform_tuple, read_model_description, sharedLibraryExtension
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.model_description import ValidationError

from flowdet_plugin.closedloop.contract import Command, DetectedObject, EgoMotion, FunctionError, FunctionSpec

log = logging.getLogger(__name__)

EGO_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(EgoMotion))
VECTORS: tuple[str, ...] = ("position", "position_std", "velocity", "velocity_std", "acceleration", "acceleration_std")
OBJECT_FIELDS: tuple[str, ...] = (
    "existence_probability",
    "measurement_time",
    "id",
    "valid",
    *(f"{v}.{axis}" for v in VECTORS for axis in "xyz"),
    "dimension.length",
    "dimension.width",
    "dimension.height",
)
OBJECT_FIELDS_TEXT = (
    "existence_probability, measurement_time, id, valid, position[_std].x|y|z, velocity[_std].x|y|z, "
    "acceleration[_std].x|y|z, dimension.length|width|height"
)
OUTPUTS: tuple[str, ...] = ("acceleration", "fcw", "braking")

REAL_TYPES = frozenset({"Real", "Float64", "Float32"})
INTEGER_TYPES = frozenset({"Integer", "Enumeration", *(f"{u}Int{n}" for u in ("", "U") for n in (8, 16, 32, 64))})
BOOLEAN_TYPES = frozenset({"Boolean"})
_OBJECT = re.compile(r"^objects\[(\d+)\]\.(.+)$")

Source = Callable[[float, EgoMotion, list[DetectedObject]], float]


def _kind(fmi_type: str) -> str | None:
    """``real``, ``integer``, ``boolean``, ``string`` or None (a type this module does not feed)."""
    if fmi_type in REAL_TYPES:
        return "real"
    if fmi_type in INTEGER_TYPES:
        return "integer"
    if fmi_type in BOOLEAN_TYPES:
        return "boolean"
    return "string" if fmi_type == "String" else None


def _accessor(fmi_version: str, fmi_type: str) -> str:
    """The fmpy method suffix that sets / gets a variable of this type: ``Real``, ``Float64``, ``Int64``, ..."""
    if fmi_version.startswith("2"):
        return "Integer" if fmi_type == "Enumeration" else fmi_type
    return "Int64" if fmi_type == "Enumeration" else fmi_type


def _number(value: Any) -> float:
    return 0.0 if value is None else float(value)


def _object_source(index: int, path: str) -> Source:
    """A getter of ``objects[index].<path>`` from the objects sorted nearest first (0 where absent)."""
    if path == "valid":
        return lambda t, ego, objects: 1.0 if index < len(objects) else 0.0
    head, _, tail = path.partition(".")

    def get(t: float, ego: EgoMotion, objects: list[DetectedObject]) -> float:
        if index >= len(objects):
            return 0.0
        value = getattr(objects[index], head)
        return _number(value if not tail or value is None else getattr(value, tail))

    return get


def parse_source(source: str) -> Source:
    """The getter that feeds an FMU input from ``(t, ego, objects sorted nearest first)``; a ValueError saying
    what in ``source`` is unknown (the module docstring lists the vocabulary)."""
    if source == "t":
        return lambda t, ego, objects: float(t)
    if source == "objects.count":
        return lambda t, ego, objects: float(len(objects))
    if source.startswith("ego."):
        name = source[4:]
        if name not in EGO_FIELDS:
            raise ValueError(f"unknown ego field {name!r}; one of {', '.join(EGO_FIELDS)}")
        return lambda t, ego, objects: _number(getattr(ego, name))
    match = _OBJECT.match(source)
    if match:
        index, path = int(match.group(1)), match.group(2)
        if path not in OBJECT_FIELDS:
            raise ValueError(f"unknown object field {path!r}; one of {OBJECT_FIELDS_TEXT}")
        return _object_source(index, path)
    raise ValueError("unknown source; one of t, ego.<field>, objects.count, objects[N].<field> (docs/functions.md)")


def _convert(kind: str, value: float) -> float | int | bool:
    if kind == "real":
        return float(value)
    if kind == "integer":
        return int(round(value))
    return bool(value > 0.5)


def _start_value(kind: str, value: Any) -> float | int | bool | str:
    """A ``params`` value as the variable's type takes it; a ValueError saying why it cannot."""
    if kind == "string":
        if not isinstance(value, str):
            raise ValueError("a String variable needs a string")
        return value
    if isinstance(value, str):
        raise ValueError(f"a {kind} variable needs a number, not a string")
    if kind == "boolean":
        if isinstance(value, bool) or value in (0, 1):
            return bool(value)
        raise ValueError("a Boolean variable needs true or false")
    if isinstance(value, bool):
        raise ValueError(f"a {kind} variable needs a number, not a boolean")
    if kind == "integer":
        if isinstance(value, float) and not value.is_integer():
            raise ValueError("an Integer variable needs a whole number")
        return int(value)
    if not math.isfinite(value):
        raise ValueError("a Real variable needs a finite number")
    return float(value)


@dataclass(frozen=True)
class _Input:
    name: str
    reference: int
    accessor: str  # the fmpy set<...> suffix
    kind: str
    source: Source


@dataclass(frozen=True)
class _Output:
    name: str
    reference: int
    accessor: str  # the fmpy get<...> suffix
    kind: str


# FMI status codes (the same in FMI 2.0 and 3.0): after a call returned Error, the FMU may only be freed (or
# reset); after Fatal, no function of it may be called at all, not even freeInstance.
FMI_ERROR = 3
FMI_FATAL = 4

# Instances given up after a Fatal status: never freed, kept here with their fmpy objects (the ctypes callbacks
# an FMI 3.0 instance was given live on them), so that nothing the library still holds is ever collected.
_ABANDONED: list[Any] = []


def _status(err: BaseException) -> int | None:
    """The FMI status of a failed call (fmpy's FMICallException), None when it was no FMI status."""
    status = getattr(err, "status", None)
    return status if isinstance(status, int) else None


class _Resources:
    """The extracted folder and the live FMU instance: released by ``FmuFunction.close`` or its finalizer.

    ``status`` is the worst FMI status a call on the live instance returned (0 while none failed): freeing
    obeys it. Calling into an FMU after a Fatal status is undefined behaviour, and a real crash with
    pythonfmu: when the Python code raises, its C++ wrapper drops its references to the slave object, its class
    and its log queue (without forgetting them) and returns Fatal; a later fmi2Terminate then calls a method
    of the freed slave and fmi2FreeInstance drops the references a second time, and the interpreter dies at a
    later garbage collection."""

    def __init__(self) -> None:
        self.folder: Path | None = None
        self.slave: Any = None
        self.initialized = False
        self.status = 0

    def failed(self, err: BaseException) -> None:
        """Note the FMI status of a failed call on the live instance (for ``free_slave``)."""
        status = _status(err)
        if status is not None:
            self.status = max(self.status, status)

    def free_slave(self) -> None:
        slave, initialized, status = self.slave, self.initialized, self.status
        self.slave, self.initialized, self.status = None, False, 0
        if slave is None:
            return
        if status >= FMI_FATAL:  # nothing may be called: give the instance up, keep what it may reference
            log.warning("fmu %s: a call returned Fatal; the instance is left unfreed", slave.modelIdentifier)
            _ABANDONED.append(slave)
            return
        try:
            if initialized and status < FMI_ERROR:  # after Error only freeInstance (or reset) is allowed
                slave.terminate()
        except Exception as err:  # noqa: BLE001  (a failing FMU must not keep the rest from being freed)
            log.warning("fmu %s: terminate failed: %s", slave.modelIdentifier, err)
            if (_status(err) or 0) >= FMI_FATAL:
                _ABANDONED.append(slave)
                return
        try:
            # the instance only, the library stays loaded: fmpy's freeInstance also unloads it, and objects a
            # library that runs Python (pythonfmu) made would then crash the interpreter when collected later
            free = getattr(slave, "fmi2FreeInstance", None) or slave.fmi3FreeInstance
            free(slave.component)
        except Exception as err:  # noqa: BLE001
            log.warning("fmu %s: freeInstance failed: %s", slave.modelIdentifier, err)

    def release(self) -> None:
        self.free_slave()
        folder, self.folder = self.folder, None
        if folder is not None:
            _forget_python(folder)
            shutil.rmtree(folder, ignore_errors=True)


def _forget_python(folder: Path) -> None:
    """Drop what an FMU that runs Python in this process (pythonfmu) left behind from ``folder``: its entries
    on ``sys.path`` and the modules imported from it, so that a later FMU imports its own code."""
    root = str(folder)
    inside = lambda p: p == root or p.startswith(root + os.sep)  # noqa: E731
    sys.path[:] = [p for p in sys.path if not inside(str(p))]
    for name, module in list(sys.modules.items()):
        if inside(str(getattr(module, "__file__", None) or "")):
            del sys.modules[name]


class FmuFunction:
    """A driving function in an FMU (module docstring), opened from ``location`` (the .fmu's absolute path).

    ``level`` is the configuration's; ``folder`` the temporary folder it is extracted to (None until the
    first ``reset`` and after ``close``)."""

    def __init__(self, config, location: str | os.PathLike) -> None:
        self.config = config
        self.path = Path(location)
        self.level = config.level
        self._where = f"fmu {config.fmu}"
        self.model_description = self._read()
        md = self.model_description
        self._version = md.fmiVersion
        self._identifier = md.coSimulation.modelIdentifier
        self._variables = {v.name: v for v in md.modelVariables}
        self._inputs = [self._input(name, source) for name, source in config.inputs.items()]
        self._outputs = self._mapped_outputs(config.outputs)
        self._params = self._start_values(config.params)
        self._resources = _Resources()
        self._finalizer = weakref.finalize(self, self._resources.release)
        self._tick = 0.0
        self._time: float | None = None  # the FMU's time: the last communication point

    # --- opening: the modelDescription and the mapping ---------------------------------------------------

    def _read(self):
        where = self._where
        if not zipfile.is_zipfile(self.path):
            raise ValueError(f"{where}: {self.path} is not an FMU (not a zip archive)")
        try:
            md = read_model_description(self.path)
        except ValidationError as err:  # e.g. pythonfmu's Booleans marked continuous: harmless, run it anyway
            log.warning("%s: modelDescription.xml does not validate (%s); reading it as it is", where, err.problems)
            md = read_model_description(self.path, validate=False)
        except Exception as err:  # noqa: BLE001  (no or a broken modelDescription.xml)
            raise ValueError(f"{where}: cannot read its modelDescription.xml: {err}") from None
        if not (md.fmiVersion.startswith("2.") or md.fmiVersion.startswith("3.")):
            raise ValueError(f"{where}: FMI {md.fmiVersion}; only FMI 2.0 and 3.0 co-simulation FMUs run")
        if md.coSimulation is None:
            raise ValueError(f"{where}: no co-simulation interface (model exchange only): export it for co-simulation")
        folder = platform if md.fmiVersion.startswith("2.") else platform_tuple
        binary = f"binaries/{folder}/{md.coSimulation.modelIdentifier}{sharedLibraryExtension}"
        with zipfile.ZipFile(self.path) as archive:
            names = archive.namelist()
        if binary not in names:
            has = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2})
            raise ValueError(f"{where}: no {binary} for this platform (it has: {', '.join(has) or 'no binaries'})")
        return md

    def _variable(self, entry: str, name: str, causality: str):
        variable = self._variables.get(name)
        if variable is None:
            same = sorted(v.name for v in self._variables.values() if v.causality == causality)
            raise ValueError(
                f"{self._where}: {entry}: no variable {name!r} in the FMU "
                f"(its {causality}s: {', '.join(same) or 'none'})"
            )
        if variable.causality != causality:
            raise ValueError(
                f"{self._where}: {entry}: variable {name!r} has causality {variable.causality}; it must be {causality}"
            )
        if variable.dimensions:
            raise ValueError(f"{self._where}: {entry}: variable {name!r} is an array; map scalars only")
        return variable

    def _input(self, name: str, source: str) -> _Input:
        entry = f"inputs {name!r} <- {source!r}"
        try:
            getter = parse_source(source)
        except ValueError as err:
            raise ValueError(f"{self._where}: {entry}: {err}") from None
        variable = self._variable(entry, name, "input")
        kind = _kind(variable.type)
        if kind not in ("real", "integer", "boolean"):
            raise ValueError(f"{self._where}: {entry}: variable {name!r} is a {variable.type}; inputs are numbers")
        return _Input(name, variable.valueReference, _accessor(self._version, variable.type), kind, getter)

    def _mapped_outputs(self, outputs: dict[str, str]) -> dict[str, _Output]:
        mapped = {}
        for key, name in outputs.items():
            entry = f"outputs {key!r} -> {name!r}"
            if key not in OUTPUTS:
                raise ValueError(f"{self._where}: {entry}: unknown output {key!r}; choose {', '.join(OUTPUTS)}")
            variable = self._variable(entry, name, "output")
            kind = _kind(variable.type)
            if key == "acceleration" and kind != "real":
                raise ValueError(f"{self._where}: {entry}: variable {name!r} is a {variable.type}; it must be a Real")
            if kind not in ("real", "integer", "boolean"):
                raise ValueError(
                    f"{self._where}: {entry}: variable {name!r} is a {variable.type}; it must be a Boolean"
                )
            mapped[key] = _Output(name, variable.valueReference, _accessor(self._version, variable.type), kind)
        if "acceleration" not in mapped:
            raise ValueError(
                f"{self._where}: outputs: no 'acceleration' entry; map the FMU's acceleration request "
                "[m/s^2] (a Real output): 'acceleration: VARIABLE'"
            )
        return mapped

    def _start_values(self, params: dict) -> list[tuple[str, int, Any]]:
        """``(accessor, value reference, value)`` per parameter, checked against the variables."""
        values = []
        for name, value in params.items():
            entry = f"params {name!r} = {value!r}"
            variable = self._variable(entry, name, "parameter")
            kind = _kind(variable.type)
            if kind is None:
                raise ValueError(f"{self._where}: {entry}: variable {name!r} is a {variable.type}; it cannot be set")
            if variable.variability == "constant":
                raise ValueError(f"{self._where}: {entry}: variable {name!r} is a constant; it cannot be set")
            try:
                converted = _start_value(kind, value)
            except ValueError as err:
                raise ValueError(f"{self._where}: {entry}: {err}") from None
            values.append((_accessor(self._version, variable.type), variable.valueReference, converted))
        return values

    # --- the contract -------------------------------------------------------------------------------------

    @property
    def folder(self) -> Path | None:
        return self._resources.folder

    def reset(self, spec: FunctionSpec) -> None:
        """A fresh FMU instance for the run ``spec`` (the previous run's is freed), its parameters set."""
        res = self._resources
        res.free_slave()
        params = self._params
        if spec.params and dict(spec.params) != dict(self.config.params):
            params = self._start_values({**self.config.params, **spec.params})
        if res.folder is None:
            res.folder = Path(tempfile.mkdtemp(prefix=f"flowdet_fmu_{self._identifier}_"))
            extract(self.path, unzipdir=res.folder)
        cls = FMU2Slave if self._version.startswith("2.") else FMU3Slave
        try:
            slave = cls(
                guid=self.model_description.guid,
                unzipDirectory=str(res.folder),
                modelIdentifier=self._identifier,
                instanceName=self.config.label,
            )
            slave.instantiate()
        except Exception as err:  # noqa: BLE001
            raise FunctionError(f"{self._where}: instantiating it failed: {err}") from None
        res.slave = slave
        try:
            for accessor, reference, value in params:
                getattr(slave, f"set{accessor}")([reference], [value])
        except Exception as err:  # noqa: BLE001
            res.failed(err)
            raise FunctionError(f"{self._where}: setting its parameters failed: {err}") from None
        self._tick = float(spec.tick_s)
        self._time = None

    def _set_inputs(self, slave, t: float, ego: EgoMotion, objects: list[DetectedObject]) -> None:
        groups: dict[str, tuple[list[int], list]] = {}
        for port in self._inputs:
            references, values = groups.setdefault(port.accessor, ([], []))
            references.append(port.reference)
            values.append(_convert(port.kind, port.source(t, ego, objects)))
        for accessor, (references, values) in groups.items():
            getattr(slave, f"set{accessor}")(references, values)

    def _get(self, slave, port: _Output) -> float | int | bool:
        return getattr(slave, f"get{port.accessor}")([port.reference])[0]

    def step(self, t: float, ego: EgoMotion, objects: list[DetectedObject]) -> Command:
        """Set the inputs, advance the FMU from the previous tick to ``t``, read the outputs."""
        res = self._resources
        slave = res.slave
        if slave is None:
            raise FunctionError(f"{self._where}: step before reset (or after close)")
        ordered = sorted(objects, key=lambda o: (o.position.x, o.id))
        call = "setting its inputs"
        try:
            if not res.initialized:
                start = float(t) - self._tick  # the first step, like every other, spans one tick up to t
                call = "initialising it"
                if self._version.startswith("2."):
                    slave.setupExperiment(startTime=start)
                    slave.enterInitializationMode()
                else:
                    slave.enterInitializationMode(startTime=start)
                self._set_inputs(slave, t, ego, ordered)
                slave.exitInitializationMode()
                res.initialized = True
                self._time = start
            else:
                self._set_inputs(slave, t, ego, ordered)
            size = float(t) - self._time
            if size <= 0.0:
                raise FunctionError(
                    f"{self._where}: step at t={t:.3f} s is not after the last one ({self._time:.3f} s)"
                )
            if abs(size - self._tick) < 1e-9:
                size = self._tick
            call = "doStep"
            done = slave.doStep(currentCommunicationPoint=self._time, communicationStepSize=size)
            if isinstance(done, tuple) and done[1]:  # FMI 3.0: terminateSimulation
                raise FunctionError(f"{self._where}: the FMU asked to end the simulation at t={t:.3f} s")
            self._time = float(t)
            call = "reading its outputs"
            values = {key: self._get(slave, port) for key, port in self._outputs.items()}
        except FunctionError:
            raise
        except Exception as err:  # noqa: BLE001  (fmpy's FMICallException and the like)
            res.failed(err)
            raise FunctionError(f"{self._where}: {call} at t={t:.3f} s failed: {err}") from None
        return Command(float(values["acceleration"]), self._flag(values, "fcw"), self._flag(values, "braking"))

    def _flag(self, values: dict, key: str) -> bool:
        if key not in values:
            return False
        return bool(values[key]) if self._outputs[key].kind == "boolean" else bool(values[key] > 0.5)

    def close(self) -> None:
        """Free the FMU and remove its temporary folder (a later ``reset`` extracts it again)."""
        self._resources.release()
        self._time = None

    def __enter__(self) -> FmuFunction:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"FmuFunction({self.path.name}, FMI {self._version}, level={self.level})"
