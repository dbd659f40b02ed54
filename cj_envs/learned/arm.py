"""The hybrid arm's learned outputs as frames: per moving disk a position and two unit vectors
(its z and x axes), made orthonormal (Gram–Schmidt, y = z × x), then the rigid wrist on the last
disk (:func:`cj_envs.models.hybrid_arm.wrist_kinematics`, exact), so the network learns only the
flexible backbone."""

from __future__ import annotations

from typing import Any

import numpy as np

from cj_envs.learned.systems import ARM_PER_DISK

__all__ = ["disk_frames", "tip_frames", "wrist_of", "tip_local"]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b over the last axis (numpy's cross costs more for small arrays)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def disk_frames(outputs: np.ndarray, params: Any, insertion: Any = 0.0) -> np.ndarray:
    """Disk frames (B, n+1, 4, 4) in the world frame from outputs (B, 9n); disk 0 is the base
    plate at z = base_length + insertion (mm)."""
    y = np.asarray(outputs, dtype=float)
    B = y.shape[0]
    per = y.reshape(B, -1, ARM_PER_DISK)
    n = per.shape[1]
    z = per[..., 3:6]
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    x = per[..., 6:9] - np.sum(per[..., 6:9] * z, axis=-1, keepdims=True) * z
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    T = np.zeros((B, n + 1, 4, 4))
    T[:, 0] = np.eye(4)
    T[:, 1:, :3, 0] = x
    T[:, 1:, :3, 1] = _cross(z, x)
    T[:, 1:, :3, 2] = z
    T[:, 1:, :3, 3] = per[..., 0:3]
    T[:, 1:, 3, 3] = 1.0
    lift = np.broadcast_to(np.asarray(params.base_length, dtype=float) + np.asarray(insertion, dtype=float), (B,))
    T[:, :, 2, 3] += lift[:, None]
    return T


def wrist_of(actuation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(pitch, roll) rad (B,) of actuation rows (B, m + 2): motor tensions, pitch, roll."""
    a = np.asarray(actuation, dtype=float)
    return a[:, -2], a[:, -1]


def tip_frames(outputs: np.ndarray, actuation: np.ndarray, params: Any, insertion: Any = 0.0,
               grip: Any = 0.0) -> np.ndarray:
    """Tip frames (B, 4, 4) of outputs (B, 9n) and actuation rows (B, m + 2)."""
    from cj_envs.models.hybrid_arm import wrist_kinematics

    D = disk_frames(outputs, params, insertion)[:, -1]
    pitch, roll = wrist_of(actuation)
    return wrist_kinematics(D, params, pitch, roll, grip)["tip_frame"]


def tip_local(pitch: np.ndarray, roll: np.ndarray, params: Any) -> np.ndarray:
    """(B, 4, 4): the tip frame (jaws closed) in the distal disk's frame for pitch, roll (B,) rad
    — :func:`~cj_envs.models.hybrid_arm.wrist_kinematics`'s chain written out for grip 0 (the
    two D-H links with α = π/2, a = 0), so the learned backend's step costs a few products."""
    from cj_envs.models.hybrid_arm import _TIP_ROT, _WRIST_BASE

    pitch, roll = np.asarray(pitch, dtype=float), np.asarray(roll, dtype=float)
    B = pitch.shape[0]
    M1 = np.zeros((B, 4, 4))
    c, s = np.cos(pitch + np.pi / 2), np.sin(pitch + np.pi / 2)
    M1[:, 0, 0], M1[:, 0, 2], M1[:, 1, 0], M1[:, 1, 2], M1[:, 2, 1], M1[:, 3, 3] = c, s, s, -c, 1.0, 1.0
    M2 = np.zeros((B, 4, 4))
    c, s = np.cos(roll), np.sin(roll)
    M2[:, 0, 0], M2[:, 0, 2], M2[:, 1, 0], M2[:, 1, 2], M2[:, 2, 1], M2[:, 3, 3] = c, s, s, -c, 1.0, 1.0
    M2[:, 2, 3] = float(params.pitch_link_length)
    T2 = _WRIST_BASE @ M1 @ M2
    out = np.zeros((B, 4, 4))
    out[:, :3, :3] = T2[:, :3, :3] @ _TIP_ROT
    out[:, :3, 3] = T2[:, :3, 3] + float(params.jaw_length) * T2[:, :3, 1]
    out[:, 3, 3] = 1.0
    return out
