"""Detector weights on disk: safetensors with the architecture, layout and training record as metadata.

Floating-point tensors are stored as float16 (half the size; the shipped pair must stay under
10 MB) and computed in float32 after loading.

Loading never unpickles: a missing, truncated or foreign file, one whose tensor bytes do not match
the digest stored beside them, or one whose tensors do not fit the declared architecture, raises
``WeightsError`` naming the file and what is wrong.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import load_file, save_file

from flowdet_plugin.common.atomic import atomic_write
from flowdet_plugin.common.tensor_digest import DIGEST_KEY, check_digest, tensor_digest
from flowdet_plugin.detectors.layout import DenseLayout
from flowdet_plugin.detectors.network import ArchSpec, GridDetector

METADATA_KEY = "flowdet"
FORMAT_VERSION = 1


class WeightsError(ValueError):
    """A weights file that cannot be used; the message names the file."""


def save_weights(path: Path, net: GridDetector, training: dict, *, integer: dict | None = None) -> None:
    """Write ``net``'s tensors and its arch/layout/training record to ``path`` (atomically); ``integer``: the
    calibration of its exact numerics (``ranges`` per convolution and how they were found, ``detectors/integer.py``)."""
    state = {
        k: (v.half() if v.is_floating_point() else v).detach().cpu().contiguous() for k, v in net.state_dict().items()
    }
    record = {
        "format": FORMAT_VERSION,
        "arch": net.arch.model_dump(mode="json"),
        "layout": net.layout.model_dump(mode="json"),
        "training": training,
        **({"integer_ranges": integer["ranges"], "integer_calibration": integer["calibration"]} if integer else {}),
        DIGEST_KEY: tensor_digest(state),
    }  # one metadata entry: safetensors writes several in no fixed order
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda tmp: save_file(state, str(tmp), metadata={METADATA_KEY: json.dumps(record)}))


def read_metadata(path: Path) -> dict:
    """The flowdet record stored in a weights file (arch, layout, training, tensor digest)."""
    path = Path(path)
    if not path.is_file():
        raise WeightsError(f"{path}: weights file not found")
    try:
        with safe_open(str(path), framework="pt") as f:
            meta = f.metadata() or {}
    except (SafetensorError, OSError, ValueError) as exc:
        raise WeightsError(f"{path}: not a readable safetensors file ({exc})") from None
    if METADATA_KEY not in meta:
        raise WeightsError(f"{path}: no flowdet metadata (not a flowdet detector weights file)")
    try:
        record = json.loads(meta[METADATA_KEY])
    except json.JSONDecodeError as exc:
        raise WeightsError(f"{path}: corrupt flowdet metadata ({exc})") from None
    if record.get("format") != FORMAT_VERSION:
        raise WeightsError(f"{path}: weights format {record.get('format')!r}, this flowdet reads {FORMAT_VERSION}")
    return record


def load_network(path: Path, device: str | torch.device = "cpu") -> tuple[GridDetector, dict]:
    """Build the network a weights file declares and load its tensors; returns (net in eval mode, record)."""
    record = read_metadata(path)
    try:
        arch, layout = ArchSpec.model_validate(record["arch"]), DenseLayout.model_validate(record["layout"])
    except (KeyError, ValueError) as exc:
        raise WeightsError(f"{path}: invalid architecture/layout metadata ({exc})") from None
    try:
        state = load_file(str(path), device="cpu")
    except (SafetensorError, OSError) as exc:
        raise WeightsError(f"{path}: truncated or corrupt tensor data ({exc})") from None
    net = GridDetector(arch, layout)
    expected = net.state_dict()
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    wrong = sorted(k for k in set(expected) & set(state) if expected[k].shape != state[k].shape)
    if missing or unexpected or wrong:
        detail = "; ".join(
            f"{label}: {', '.join(keys[:3])}{' ...' if len(keys) > 3 else ''}"
            for label, keys in (("missing", missing), ("unexpected", unexpected), ("wrong shape", wrong))
            if keys
        )
        raise WeightsError(f"{path}: tensors do not match the declared architecture ({detail})")
    damaged = check_digest(state, record, path)
    if damaged:
        raise WeightsError(damaged)
    net.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in state.items()})
    return net.to(device).eval(), record
