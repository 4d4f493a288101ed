"""Small vector and rotation helpers of the body model, batched over frames (last axis xyz)."""

from __future__ import annotations

from typing import Literal

import numpy as np
from scipy.spatial.transform import Rotation

EPS = 1e-12

#: scipy's intrinsic Tait-Bryan axis sequences (upper case: rotating axes)
EulerSeq = Literal["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"]


def unit(v: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Row-wise unit vectors of (..., 3) `v`; `fallback` (broadcastable) where |v| ~ 0."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    fb = np.broadcast_to(fallback, v.shape)
    return np.where(n > 1e-9, v / np.maximum(n, EPS), fb)


def cross(a: np.ndarray | list[float], b: np.ndarray | list[float]) -> np.ndarray:
    """Cross product over the last axis (broadcasting), cheaper than `np.cross` for (T, 3)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot product over the last axis."""
    return np.einsum("...i,...i->...", a, b)


def rodrigues(k: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotations by `theta` (T,) rad about unit axes `k` (T, 3)."""
    kx, ky, kz = k[:, 0], k[:, 1], k[:, 2]
    z = np.zeros_like(kx)
    K = np.stack([z, -kz, ky, kz, z, -kx, -ky, kx, z], axis=-1).reshape(-1, 3, 3)
    s, c = np.sin(theta)[:, None, None], np.cos(theta)[:, None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def rot_z(a: float) -> np.ndarray:
    """(3, 3) rotation by `a` rad about z."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def smooth_cap(x: np.ndarray, onset: np.ndarray | float, cap: np.ndarray | float) -> np.ndarray:
    """Identity below `onset`, then ``onset + w·tanh((x - onset)/w)`` with ``w = cap - onset``:
    C¹, increasing, and below `cap`."""
    w = np.maximum(np.asarray(cap) - onset, EPS)
    return np.where(x > onset, onset + w * np.tanh((x - onset) / w), x)


def turn(a: np.ndarray, b: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Unit vectors at `angle` (T,) rad from unit `a` (T, 3), turned toward unit `b` (T, 3)."""
    perp = b - dot(a, b)[:, None] * a
    perp = unit(perp, unit(cross(a, [0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0])))
    return np.cos(angle)[:, None] * a + np.sin(angle)[:, None] * perp


def euler_unwrapped(mats: np.ndarray, seq: EulerSeq) -> np.ndarray:
    """(T, 3) Euler angles (rad, scipy's `seq`) of (T, 3, 3) rotations, unwrapped over frames."""
    ang = Rotation.from_matrix(mats).as_euler(seq)
    return np.unwrap(ang, axis=0)
