"""Predictor checkpoints: one ``.npz`` holding the name, config, layout, package versions and
fitted state. Written atomically; a corrupted file or one from another layout gives a clear error.

`Predictor.save` and `Predictor.load` call the functions here; this module needs the registry
(to rebuild a predictor by name) but not `baselines.base`, which imports it.
"""

from __future__ import annotations

import json
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from baselines.registry import get as get_predictor_class
from human_models import Layout
from human_models.fileio import atomic_open

if TYPE_CHECKING:
    from baselines.base import Predictor

CHECKPOINT_FORMAT = "reach-envs/predictor"
CHECKPOINT_VERSION = 1


class CheckpointError(ValueError):
    """A predictor checkpoint is missing, corrupted or does not fit."""


def package_versions() -> dict[str, str]:
    """Versions of this package and its core dependencies (for provenance)."""
    out = {}
    for dist in ("reach-envs", "numpy", "scipy", "torch", "scikit-learn", "gymnasium", "pybullet"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def _split_state(state: dict[str, Any]) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """JSON part and array part of a state dict (arrays keyed by their dotted path)."""
    arrays: dict[str, np.ndarray] = {}

    def walk(v: Any, key: str) -> Any:
        if isinstance(v, np.ndarray):
            arrays[key] = v
            return {"__array__": key}
        if isinstance(v, dict):
            return {str(k): walk(x, f"{key}.{k}") for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [walk(x, f"{key}.{i}") for i, x in enumerate(v)]
        if isinstance(v, np.generic):
            return v.item()
        return v

    return walk(state, "state"), arrays


def _join_state(obj: Any, arrays: dict[str, np.ndarray]) -> Any:
    if isinstance(obj, dict):
        if set(obj) == {"__array__"}:
            return arrays[obj["__array__"]]
        return {k: _join_state(v, arrays) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_join_state(v, arrays) for v in obj]
    return obj


def load_weights(net: Any, weights: dict[str, Any]) -> None:
    """Put `weights` (name -> array, as a checkpoint stores a torch module's state dict) into
    the module `net` (float32, exact) and set it to evaluation mode.

    Raises:
        ValueError: a weight is missing, extra or of the wrong shape (the message names it).
    """
    import torch

    expected = net.state_dict()
    if set(weights) != set(expected):
        raise ValueError(
            f"weights {sorted(weights)} do not match the config's network {sorted(expected)}"
        )
    loaded = {}
    for k, ref in expected.items():
        arr = np.asarray(weights[k])
        if tuple(arr.shape) != tuple(ref.shape):
            raise ValueError(f"weight {k!r} has shape {arr.shape}, expected {tuple(ref.shape)}")
        loaded[k] = torch.from_numpy(arr.astype(np.float32, copy=True))
    net.load_state_dict(loaded, strict=True)
    net.eval()


def save_predictor(predictor: Predictor, path: Path) -> Path:
    """Write `predictor` (name, config, fitted layout, state) to `path` atomically; a missing
    ``.npz`` suffix is added. Returns the path written."""
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    state_json, arrays = _split_state(predictor.get_state())
    layout = predictor.fitted_layout
    header = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "name": predictor.name,
        "config": predictor.config.to_dict(),
        "layout": None if layout is None else layout.to_dict(),
        "versions": package_versions(),
        "state": state_json,
    }
    blob = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)
    with atomic_open(path, "wb") as fh:
        # allow_pickle: numpy's default, named so that **arrays fills only the arrays
        np.savez(fh, __header__=blob, allow_pickle=True, **arrays)
    return path


def read_header(path: Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Header and arrays of a checkpoint; `CheckpointError` if unreadable."""
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise CheckpointError(f"{path}: no such checkpoint") from None
    except Exception as exc:
        raise CheckpointError(
            f"{path}: not a readable predictor checkpoint ({exc}); re-create it with "
            "predictor.save(path) or `reach-envs train-predictor`"
        ) from exc
    if "__header__" not in arrays:
        raise CheckpointError(f"{path}: no header; is this a file written by Predictor.save?")
    try:
        header = json.loads(arrays.pop("__header__").tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{path}: corrupted header ({exc})") from exc
    if header.get("format") != CHECKPOINT_FORMAT or header.get("version") != CHECKPOINT_VERSION:
        raise CheckpointError(
            f"{path}: format {header.get('format')!r} v{header.get('version')!r}, expected "
            f"{CHECKPOINT_FORMAT!r} v{CHECKPOINT_VERSION}"
        )
    return header, arrays


def load_predictor(path: Path, *, layout: Layout | None = None) -> Predictor:
    """Rebuild the predictor saved at `path`, fitted.

    Args:
        layout: when given, the checkpoint must have been fitted on this layout
            (else `CheckpointError` naming both).
    """
    header, arrays = read_header(path)
    try:
        cls = get_predictor_class(header["name"])
        pred = cls(**{**cls.legacy_defaults, **header["config"]})
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: cannot rebuild the predictor ({exc})") from exc
    fitted = None if header["layout"] is None else Layout.from_dict(header["layout"])
    if fitted is not None and layout is not None and not fitted.equals(layout):
        raise CheckpointError(
            f"{path}: fitted on layout {fitted.name!r}, but layout {layout.name!r} was asked "
            "for; train a predictor on this layout"
        )
    try:
        pred.restore(_join_state(header["state"], arrays), fitted)
    except (KeyError, ValueError, TypeError, RuntimeError) as exc:
        raise CheckpointError(f"{path}: state does not fit {header['name']!r} ({exc})") from exc
    pred.checkpoint_versions = header.get("versions", {})
    return pred
