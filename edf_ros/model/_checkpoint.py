"""Model checkpoints: config, weights, format version and content hash, in one file.

The file is a plain ``torch.save`` of a dict of str, int, float, list and
tensors, so it loads with ``torch.load(weights_only=True)``: no arbitrary
object is ever unpickled. The content hash (sha256 over the config as
canonical JSON and every tensor's name, dtype, shape and bytes) catches
truncated or edited files that still unpickle. Writes are atomic.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import struct
import zipfile
from typing import Any

import torch

from edf_ros.atomic import atomic_open
from edf_ros.config import ConfigError, config_from_dict, config_to_dict
from edf_ros.model._config import EDFConfig
from edf_ros.model._edf import EDFModel

__all__ = ["CHECKPOINT_FORMAT_VERSION", "CheckpointError", "load_checkpoint", "save_checkpoint"]

CHECKPOINT_FORMAT_VERSION = 1
_KIND = "edf_ros.model.EDFModel"


class CheckpointError(ValueError):
    """A checkpoint file is unreadable, corrupt, or does not match the expected config."""


def content_hash(config: dict[str, Any], state: dict[str, torch.Tensor]) -> str:
    """sha256 hex digest of a config dict and a state dict."""
    digest = hashlib.sha256(json.dumps(config, sort_keys=True).encode())
    for name in sorted(state):
        tensor = state[name].detach().cpu().contiguous()
        digest.update(f"{name}|{tensor.dtype}|{tuple(tensor.shape)}|".encode())
        digest.update(tensor.reshape(-1).view(torch.uint8).numpy().tobytes())
    return digest.hexdigest()


def save_checkpoint(
    model: EDFModel, path: str | os.PathLike, metadata: dict[str, Any] | None = None
) -> str:
    """Write ``model`` to ``path`` atomically (temporary file, then rename).

    Args:
        model: the model to save.
        path: destination file.
        metadata: optional plain data (str, int, float, bool, lists, dicts) kept alongside.

    Returns:
        The content hash written into the file.
    """
    config = config_to_dict(model.config)
    state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
    digest = content_hash(config, state)
    payload = {
        "kind": _KIND,
        "format_version": CHECKPOINT_FORMAT_VERSION,
        "config": config,
        "state_dict": state,
        "content_hash": digest,
        "metadata": metadata or {},
    }
    with atomic_open(path, "wb") as stream:
        torch.save(payload, stream)
    return digest


def _config_diff(expected: dict[str, Any], found: dict[str, Any], prefix: str = "") -> list[str]:
    diffs = []
    for key in sorted(set(expected) | set(found)):
        a, b = expected.get(key), found.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            diffs += _config_diff(a, b, f"{prefix}{key}.")
        elif a != b:
            diffs.append(f"{prefix}{key}: expected {a!r}, checkpoint has {b!r}")
    return diffs


def load_checkpoint(
    path: str | os.PathLike,
    expected_config: EDFConfig | None = None,
    map_location: str | torch.device = "cpu",
) -> EDFModel:
    """Load a model written by :func:`save_checkpoint`.

    Args:
        path: the checkpoint file.
        expected_config: if given, the checkpoint's config must equal it.
        map_location: device for the weights.

    Returns:
        The model, in eval mode, with the checkpoint's config.

    Raises:
        CheckpointError: unreadable or corrupt file, wrong format version, hash mismatch,
            or a config different from ``expected_config`` (the message lists the fields).
    """
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True)
    except (
        OSError,
        RuntimeError,
        EOFError,
        ValueError,
        struct.error,  # a file of a few bytes fails in the legacy-format header
        pickle.UnpicklingError,
        zipfile.BadZipFile,
    ) as error:
        raise CheckpointError(f"{path}: not a readable checkpoint ({error})") from error
    if not isinstance(payload, dict) or payload.get("kind") != _KIND:
        raise CheckpointError(f"{path}: not an EDF model checkpoint")
    version = payload.get("format_version")
    if version != CHECKPOINT_FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint format version {version}, expected {CHECKPOINT_FORMAT_VERSION}"
        )
    config_dict, state = payload.get("config"), payload.get("state_dict")
    if not isinstance(config_dict, dict) or not isinstance(state, dict):
        raise CheckpointError(f"{path}: checkpoint lacks its config or weights")
    if content_hash(config_dict, state) != payload.get("content_hash"):
        raise CheckpointError(f"{path}: content hash mismatch: the file is corrupt or was edited")
    try:
        config = config_from_dict(EDFConfig, config_dict, where=str(path))
    except ConfigError as error:
        raise CheckpointError(f"{path}: invalid config in checkpoint: {error}") from error
    if expected_config is not None:
        diffs = _config_diff(config_to_dict(expected_config), config_to_dict(config))
        if diffs:
            raise CheckpointError(
                f"{path}: checkpoint config does not match the expected config: "
                + "; ".join(diffs)
            )
    dtype = state["channel_logits"].dtype if "channel_logits" in state else torch.float32
    previous = torch.get_default_dtype()
    torch.set_default_dtype(dtype)  # e3nn builds its constants in the default dtype
    try:
        model = EDFModel(config)
    finally:
        torch.set_default_dtype(previous)
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as error:
        raise CheckpointError(f"{path}: weights do not fit the config: {error}") from error
    return model.to(map_location).eval()
