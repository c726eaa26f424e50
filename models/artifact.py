"""Model artifact container: one bytes blob, no pickle anywhere.

Layout (all integers little-endian)::

    offset 0   12 bytes  magic  b"EXOTUNE-MQF\\n"
    offset 12  4 bytes   uint32 container version (1)
    offset 16  8 bytes   uint64 n = length of the manifest
    offset 24  n bytes   manifest, UTF-8 JSON object (no NaN/Infinity)
    offset 24+n ...      safetensors bytes (the weights)

The manifest records ``tensors_sha256``, the SHA-256 of the safetensors
bytes; loading refuses a blob whose weights do not match it, a wrong magic
(e.g. a pickle or a ``torch.save`` zip), a truncated blob or a manifest that
is not a JSON object.  Parsing uses only ``json`` and ``safetensors`` (which
reads raw little-endian arrays), so nothing is ever unpickled.
"""

from __future__ import annotations

import hashlib
import json
import math
import struct
from typing import Any

import numpy as np
import torch
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save

MAGIC = b"EXOTUNE-MQF\n"
CONTAINER_VERSION = 1
_HEADER = struct.Struct("<12sIQ")
MAX_MANIFEST = 64 * 1024 * 1024


class ArtifactError(ValueError):
    """The bytes are not a valid exotune MQF artifact."""


def plain(obj: Any) -> Any:
    """Recursively convert to plain JSON-able Python: numpy scalars -> int/float, NaN/inf -> None, tuples -> lists."""
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return plain(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, torch.Tensor):
        return plain(obj.detach().cpu().numpy())
    return str(obj)


def pack(manifest: dict[str, Any], tensors: dict[str, torch.Tensor]) -> bytes:
    weights = st_save({k: v.detach().contiguous().cpu() for k, v in sorted(tensors.items())})
    manifest = dict(manifest)
    manifest["tensors_sha256"] = hashlib.sha256(weights).hexdigest()
    body = json.dumps(
        plain(manifest), allow_nan=False, sort_keys=True, separators=(",", ":")
    ).encode()
    return _HEADER.pack(MAGIC, CONTAINER_VERSION, len(body)) + body + weights


def unpack(blob: bytes) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    if not isinstance(blob, (bytes, bytearray, memoryview)):
        raise ArtifactError("artifact must be bytes")
    blob = bytes(blob)
    if len(blob) < _HEADER.size:
        raise ArtifactError("artifact too short to be an exotune model")
    magic, version, n = _HEADER.unpack_from(blob, 0)
    if magic != MAGIC:
        raise ArtifactError(
            "not an exotune MQF artifact (bad magic; pickles and torch.save files are refused)"
        )
    if version != CONTAINER_VERSION:
        raise ArtifactError(f"unsupported container version {version}")
    if n > MAX_MANIFEST or _HEADER.size + n > len(blob):
        raise ArtifactError("truncated artifact: manifest length exceeds the blob")
    try:
        manifest = json.loads(blob[_HEADER.size : _HEADER.size + n].decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ArtifactError(f"manifest is not valid JSON: {e}") from None
    if not isinstance(manifest, dict):
        raise ArtifactError("manifest must be a JSON object")
    weights = blob[_HEADER.size + n :]
    if manifest.get("tensors_sha256") != hashlib.sha256(weights).hexdigest():
        raise ArtifactError(
            "weights do not match the manifest's tensors_sha256 (tampered or truncated)"
        )
    try:
        tensors = st_load(weights)
    except Exception as e:  # safetensors raises its own error type
        raise ArtifactError(f"weights are not valid safetensors: {e}") from None
    return manifest, tensors
