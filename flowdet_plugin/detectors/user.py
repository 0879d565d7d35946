"""A user's own detector, named by one string (``--detector REF``, ``ScenarioEnv(detector=REF)``):

- ``PATH.onnx``: an ONNX model with its layout file beside it (``PATH.layout.json``, ``onnx_adapter.py``);
- ``FILE.py:Class`` or ``package.module:Class``: a Python class keeping the contract of ``python_adapter.py``.

``parse_detector_ref`` reads the string (files resolved to absolute paths, so a worker in another folder
finds them), ``detector_digest`` is what run keys and the latency cache hold of it, ``detector_class``
imports a Python form's class and ``open_user_detector`` builds the detector. Every error is one line
naming the argument and the file. Parsing and digesting run none of the user's code.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import sys
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict

from flowdet_plugin.common.file_digest import file_digest

ONNX_SUFFIX, PYTHON_SUFFIX = ".onnx", ".py"
METHOD = "raw_outputs"  # what a Python detector must define (python_adapter.py)
CONTRACT = 'docs/detectors.md, "Your own detector"'
FORMS = "a .onnx model (its .layout.json beside it), FILE.py:Class or package.module:Class"


class DetectorRef(BaseModel):
    """A parsed reference: its ``kind``, the file whose bytes it is (the model, the ``.py`` file or the module's
    source file) and, for the Python forms, the module and the class."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    kind: Literal["onnx", "python"]
    path: Path
    module: str | None = None  # the module form's dotted name; None for a file
    class_name: str | None = None

    @property
    def spelled(self) -> str:
        """The reference as a string that parses back to this one (files as absolute paths)."""
        if self.kind == "onnx":
            return str(self.path)
        return f"{self.module or self.path}:{self.class_name}"

    @property
    def layout_path(self) -> Path | None:
        """An ONNX model's layout file (``model.onnx`` -> ``model.layout.json``); None for a class."""
        return self.path.with_suffix(".layout.json") if self.kind == "onnx" else None

    @property
    def shown(self) -> str:
        """How messages name it: the file, and the class for the Python forms."""
        where = self.module or str(self.path)
        return where if self.class_name is None else f"{where}:{self.class_name}"


def is_detector_ref(text: str) -> bool:
    """``text`` names a user's detector (a ``.onnx`` path or a ``...:Class`` form), not a shipped or safetensors one."""
    return str(text).endswith(ONNX_SUFFIX) or ":" in str(text)


def parse_detector_ref(text: str, *, argument: str | None = "detector") -> DetectorRef:
    """The reference ``text`` names; a ``ValueError`` of one line starting ``argument: FILE:`` for a missing
    file, a wrong suffix, a model without its layout file or a module that cannot be found (``argument``
    None: the message starts at the file, as a config field's validator wants it)."""
    try:
        return _parse(str(text).strip())
    except ValueError as exc:
        raise ValueError(f"{argument}: {exc}" if argument else str(exc)) from None


def _parse(text: str) -> DetectorRef:
    if not text:
        raise ValueError(f"empty; expected {FORMS}")
    if text.endswith(ONNX_SUFFIX) or ":" not in text:
        path = Path(text).expanduser()
        if path.suffix == PYTHON_SUFFIX:
            raise ValueError(f"{path}: name the class in it, {path}:Class")
        if path.suffix != ONNX_SUFFIX:
            raise ValueError(f"{path}: expected {FORMS}, not a {path.suffix or 'suffix-less'} file")
        _need_file(path, "ONNX model")
        ref = DetectorRef(kind="onnx", path=path.resolve())
        if not ref.layout_path.is_file():
            raise ValueError(f"{path}: its layout file {ref.layout_path.name} is not beside it ({CONTRACT})")
        return ref
    where, _, class_name = text.rpartition(":")
    if not class_name.isidentifier():
        raise ValueError(f"{text}: {class_name!r} after ':' is not a class name; expected {FORMS}")
    path = Path(where).expanduser()
    if path.suffix == PYTHON_SUFFIX:
        _need_file(path, "Python file")
        return DetectorRef(kind="python", path=path.resolve(), class_name=class_name)
    if "/" in where or not all(part.isidentifier() for part in where.split(".")):
        raise ValueError(f"{where}: expected {FORMS}; a class is named in a .py file or a dotted module")
    return DetectorRef(kind="python", path=_module_source(where), module=where, class_name=class_name)


def _need_file(path: Path, what: str) -> None:
    if not path.is_file():
        raise ValueError(f"{path}: no such {what}" + (" (it is a folder)" if path.is_dir() else ""))


def _module_source(module: str) -> Path:
    """The source file of an importable module (its parent packages are imported to find it)."""
    try:
        spec = importlib.util.find_spec(module)
    except ModuleNotFoundError:
        spec = None  # a parent package that is not there
    except (ImportError, ValueError) as exc:
        raise ValueError(f"{module}: cannot be found ({type(exc).__name__}: {exc})") from None
    if spec is None:
        raise ValueError(f"{module}: no such module importable from this Python")
    origin = Path(spec.origin) if spec.origin not in (None, "built-in", "frozen") else None
    if origin is None or origin.suffix != PYTHON_SUFFIX or not origin.is_file():
        raise ValueError(f"{module}: has no .py source file to digest ({spec.origin})")
    return origin.resolve()


def detector_digest(ref: DetectorRef) -> str:
    """SHA-256 (hex) of what the detector is: an ONNX model's bytes and its layout file's, or a Python form's
    source file bytes and the class name. The same bytes under another path give the same digest."""
    digest = hashlib.sha256()
    if ref.kind == "onnx":
        digest.update(f"onnx\0{file_digest(ref.path)}\0{file_digest(ref.layout_path)}".encode())
    else:
        digest.update(f"python\0{file_digest(ref.path)}\0{ref.class_name}".encode())
    return digest.hexdigest()


def detector_class(ref: DetectorRef) -> type:
    """A Python form's class, imported (its module's code runs here); a ``ValueError`` naming the file when it
    has no such class or the class lacks ``raw_outputs``."""
    if ref.kind != "python":
        raise ValueError(f"detector: {ref.shown}: an ONNX model has no class")
    module = _import(ref)
    found = getattr(module, ref.class_name, None)
    if not inspect.isclass(found):
        classes = sorted(n for n, v in vars(module).items() if inspect.isclass(v) and v.__module__ == module.__name__)
        listed = f"it defines {', '.join(classes)}" if classes else "it defines no class"
        raise ValueError(f"detector: {ref.module or ref.path}: no class {ref.class_name!r} ({listed})")
    if not callable(getattr(found, METHOD, None)):
        raise ValueError(f"detector: {ref.shown}: the class has no {METHOD}(batch) method ({CONTRACT})")
    return found


def _import(ref: DetectorRef):
    """The module of a Python form: imported by name, or loaded from its file under a name of its digest (so
    an edited file is a new module, and one file is run once per process)."""
    if ref.module is not None:
        try:
            return importlib.import_module(ref.module)
        except Exception as exc:  # noqa: BLE001  (the user's module may raise anything while it loads)
            raise ValueError(f"detector: {ref.module}: importing it failed ({type(exc).__name__}: {exc})") from None
    name = f"flowdet_user_detector_{detector_digest(ref)[:16]}"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, ref.path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # what the module's own dataclasses and pickling look up while it runs
    try:
        spec.loader.exec_module(module)
    except Exception as exc:  # noqa: BLE001
        del sys.modules[name]
        raise ValueError(f"detector: {ref.path}: running it failed ({type(exc).__name__}: {exc})") from None
    return module


def _takes_device(cls: type) -> bool:
    """The constructor has a ``device`` parameter (or ``**kwargs``)."""
    try:
        params = inspect.signature(cls).parameters.values()
    except (TypeError, ValueError):  # a signature Python cannot read: construct it without arguments
        return False
    return any(p.name == "device" or p.kind is p.VAR_KEYWORD for p in params)


def open_user_detector(ref: DetectorRef, device: str | None = None):
    """The detector ``ref`` names, as a ``GridModel`` (our preprocessing, decoding, thresholds and NMS around
    its raw grids). ``device``: where a Python class puts its network (default: cuda where torch sees one)."""
    from flowdet_plugin.detectors.model import INFERENCE_THREADS, default_device

    if ref.kind == "onnx":
        from flowdet_plugin.detectors.onnx_adapter import OnnxDetector, read_declaration

        try:
            declaration = read_declaration(ref.layout_path)
        except ValueError as exc:
            raise ValueError(f"detector: {exc}") from None
        return OnnxDetector(ref.path, declaration, threads=INFERENCE_THREADS)
    from flowdet_plugin.detectors.python_adapter import PythonDetector

    cls = detector_class(ref)
    takes_device = _takes_device(cls)
    try:
        instance = cls(device=device or default_device()) if takes_device else cls()
    except Exception as exc:  # noqa: BLE001
        raise ValueError(f"detector: {ref.shown}: its constructor failed ({type(exc).__name__}: {exc})") from None
    return PythonDetector(instance, f"{ref.path.name if ref.module is None else ref.module}:{ref.class_name}")


def keyed_detector(text: str, *, argument: str | None = "detector") -> tuple[str, str]:
    """A user's detector as a task carries it: its digest (in the run key) and its reference as it parses back
    (the file, out of the key: ``params["locations"]["detector"]``)."""
    ref = parse_detector_ref(text, argument=argument)
    return detector_digest(ref), ref.spelled


def task_detector(params: dict) -> str | None:
    """Where a sweep or suite task's user detector lies (None without one), refused when its bytes are no longer
    those its key was made with (``params["detector"]``, their digest; ``params["locations"]["detector"]``)."""
    if params.get("detector") is None:
        return None
    location = params["locations"]["detector"]
    if detector_digest(parse_detector_ref(location)) != params["detector"]:
        raise ValueError(f"detector: {location} changed since the sweep started; run the sweep again to key it anew")
    return location
