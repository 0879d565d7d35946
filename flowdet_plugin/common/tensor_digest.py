"""A digest of a state dict's tensors, stored in a weights file's metadata and checked on load.

A safetensors header can be intact while the tensor bytes behind it are damaged (a flipped bit, a
bad copy): the file loads and the model silently scores nothing. Hashing every tensor's name,
dtype, shape and bytes at save time and again at load time catches that.
"""

from __future__ import annotations

import hashlib

import torch

DIGEST_KEY = "tensor_sha256"


def tensor_digest(state: dict[str, torch.Tensor]) -> str:
    """SHA-256 (hex) over the tensors of ``state`` in name order, as they are stored."""
    digest = hashlib.sha256()
    for name in sorted(state):
        t = state[name].detach().cpu().contiguous()
        digest.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        digest.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return digest.hexdigest()


def check_digest(state: dict[str, torch.Tensor], metadata: dict, path) -> str | None:
    """None when ``state`` matches the digest in ``metadata``, else what is wrong (naming ``path``)."""
    expected = metadata.get(DIGEST_KEY)
    if expected is None:
        return f"{path}: no {DIGEST_KEY} in its metadata, so its tensors cannot be checked (save it again with flowdet)"
    if tensor_digest(state) != expected:
        return f"{path}: tensor data does not match its digest (the file is damaged; restore or retrain it)"
    return None
