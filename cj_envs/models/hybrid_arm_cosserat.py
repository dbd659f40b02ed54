"""Cosserat (Kirchhoff rod) statics of the shaft-driven hybrid arm: bending *and* torsion.

The PCC model of :mod:`cj_envs.models.hybrid_arm` (the paper's) makes every inter-disk unit a
torsion-free circular arc. That is the limit of a backbone that cannot twist, and the arm's
backbone is a 1 mm NiTi wire whose torsional stiffness GJ = EI_b/(1 + ν) is 0.75 of its own
bending stiffness and 0.43-0.55 of a unit's once the shafts' bending stiffness is counted. When the arm bends
sideways, gravity (or a tip force off the bending plane) has a moment about the backbone's own
axis, the backbone twists, and the arm sags further than PCC predicts (issue 17). This module
solves the same arm as a rod that bends and twists; :func:`solve_statics_cosserat` takes and
returns what :func:`cj_envs.models.hybrid_arm.solve_statics` does.

Model
-----
* The backbone is a Kirchhoff rod (inextensible, unshearable) with a straight reference shape:
  ``p' = R e_z``, ``R' = R û``, body-frame curvature/twist ``u = K_j⁻¹ Rᵀ m`` with
  ``K_j = diag(EI_j, EI_j, GJ)`` in unit j (between disks j−1 and j).
  ``EI_j`` is the PCC model's (backbone + each flexible shaft passing the unit);
  ``GJ = G_b π d⁴/32``, ``G_b = E_b / (2 (1 + ν))`` of the backbone alone -- the shafts spin in
  their bearings and add no torsional stiffness -- or ``params.backbone_GJ`` when it is set
  (:func:`torsional_stiffness`; ν = ``params.backbone_poisson``, 0.33 for NiTi).
* Loads act at the disks only (zero-thickness disks): the shafts are straight chords between
  their holes in consecutive disks (hole at the wiring radius and the shaft's angle, in the disk
  frame), frictionless with constant tension, so a shaft pushes disk i with ``T (d_{i+1} − d_i)``
  at its hole where it changes direction and with ``−T d_k`` where it terminates (``d_i`` the
  unit chord from disk i−1's hole to disk i's) -- exactly the PCC model's shaft forces. The disk
  weights and the backbone's weight are *lumped at the disk centres* (half of each unit on each
  end disk, ``params.disk_point_masses``, as in the PCC model, so that the two models differ by
  their kinematics only; the backbone weighs 0.06 g per unit against 2.4 g per disk). The
  wrist's weight acts at its centroid, the tip load (and a payload's weight) at the jaw tip.
* Between disks there is no load, so the internal force ``n`` is constant and the internal
  moment about the rod's point is ``m(s) = m_0 + n × (p(s) − p_0)`` (``n' = 0``,
  ``m' + p' × n = 0``): a unit's shape depends only on the internal force and moment at its
  start. At disk j the rod's internal load jumps by the disk's load, ``n(s_j⁻) = n(s_j⁺) + F_j``,
  ``m(s_j⁻) = m(s_j⁺) + M_j`` (``M_j`` about the disk centre); the end is free,
  ``n(L⁺) = m(L⁺) = 0``.

Solution: multiple shooting. The unknowns are the internal force and moment at the start of
every unit, in that unit's base-disk frame (6n numbers); each unit is integrated from them on its
own (all units at once, in parallel: ``steps_per_unit`` steps of the fourth-order
Runge-Kutta-Munthe-Kaas method on SE(3)), the unit transforms are chained from the base, and the
residual is the 6n jump and end conditions, in the disk frames (forces times the disk spacing,
so that every entry is in N·mm). Newton's method with a finite-difference Jacobian (the six
perturbations of every unit integrated in one call), Broyden updates, a backtracking line
search and, for elements that still fail, MINPACK's hybrid method. A warm start takes a
previous state of either model: the internal loads that balance its shape under the new
actuation, and (a Cosserat state's) Jacobian; cold, the loads that balance the straight arm.
Non-convergence is reported per element (``converged``, ``residual``), never hidden, never NaN.

Everything is batched over leading axes: tensions (..., m), tip loads (..., 3 | 6), insertion
(...,), wrist (..., 3) and params from :func:`cj_envs.models._params.stack_params`; each element
has its own Newton iteration (a converged one stops, the others go on).

When the PCC model is good enough
---------------------------------
Tip of the dual arm with its wrist (backbone + wrist, 143 mm), PCC vs Cosserat, over 200
env-like actuations (motor tensions uniform in 2-50 N through the guide tubes of
:func:`~cj_envs.models.hybrid_arm.transmitted_tension`, wrist pitch ±90°, roll ±180°, grip
0-60°), both solved to 1e-6 N·mm (``scripts/bench_hybrid_arm_cosserat.py``, seed 0; measured
after issue 13's guide tube, shaft layout and base stretch)::

    loads                 Cosserat − PCC, median / p95 / max     rigid torsion (GJ × 1e6)    twist, median / max
    gravity off           0.47 / 0.83 / 1.02 mm (0.33/0.58/0.71 %)   the same                  0.00° / 0.00°
    gravity on            1.73 / 6.66 / 9.12 mm (1.2/4.7/6.4 %)      0.48 / 0.82 / 1.04 mm     2.2° / 7.1°
    gravity + 20 g tip    4.04 / 18.5 / 35.0 mm (2.8/13.0/24 %)      0.49 / 0.79 / 1.28 mm     6.3° / 24.5°

* PCC is good enough (under 1 % of the length, below the paper's own 2.67 % / 5.97 % model
  errors) when nothing twists the backbone: gravity off, i.e. an arm hanging or standing along
  the gravity axis, or bends that stay in the vertical plane, and tip loads in the bending plane.
  What is left then is the curvature varying within a 12.5 mm unit (the rigid-torsion column),
  which shrinks with the unit length.
* Use the Cosserat model when the arm lies horizontally and bends sideways, above all with a
  payload or a tip force out of the bending plane: gravity twists the backbone (up to 7°, 24°
  with 20 g) and the tip sags by up to 6 % (24 %) more than PCC predicts. A policy trained on
  PCC there will not transfer, and a MuJoCo model whose rod twists should be checked against
  this model, not the PCC one.
* Cost (same run, a shared 2-core machine): a cold solve 4.0× the PCC one, an env-like
  warm-started walk 3.6×, a batched solve (N = 200) 6.5× per problem (earlier runs: 2.9-8.0×).

Units: mm, N, N·mm, rad. Pure numpy/scipy, deterministic, no RNG and no gymnasium import.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from scipy import optimize

from cj_envs.models.hybrid_arm import DEFAULT_TOL, HybridArmParams, _cross, forward_kinematics, wrist_kinematics

__all__ = [
    "CosseratArmState",
    "solve_statics_cosserat",
    "cosserat_residual",
    "cosserat_potential_energy",
    "torsional_stiffness",
    "DEFAULT_STEPS_PER_UNIT",
]

DEFAULT_STEPS_PER_UNIT = 3
"""RK-Munthe-Kaas steps per unit. Against 16 steps, the dual arm's tip moves by a median 0.004 mm
and at most 0.007 mm at 3 steps (0.02 / 0.05 mm at 2, 0.001 / 0.002 mm at 4) over 100 env-like
actuations (motor tensions uniform in 2-20 N), whose tips bend up to ~110 mm off the axis. The
textbook cases (a pure moment) are exact at any number of steps."""

_FD_STEP = 1e-5  # N·mm: finite-difference step of the unknowns (ℓ·n and m are O(1-1000) N·mm)
_MAX_BEND_STEP = 0.5  # rad: a Newton step changes no unit's bending by more than about this
_BROYDEN_ACCEPT = 0.5  # a quasi-Newton step is kept when it shrinks |r| by this factor; else a fresh Jacobian
_POISSON_DEFAULT = 0.33  # NiTi, used while the params do not carry backbone_poisson


def torsional_stiffness(params: HybridArmParams) -> Any:
    """GJ of the backbone alone, N·mm²: ``params.backbone_GJ`` when set, else
    ``E_b / (2 (1 + ν)) · π d⁴/32`` with ν = ``params.backbone_poisson`` (0.33 for NiTi).

    A float, or an (N,) array for batched params whose moduli differ.
    """
    nu = np.asarray(getattr(params, "backbone_poisson", _POISSON_DEFAULT), dtype=float)
    d = np.asarray(params.backbone_diameter, dtype=float)
    derived = np.asarray(params.backbone_E, dtype=float) / (2.0 * (1.0 + nu)) * math.pi * d**4 / 32.0
    override = getattr(params, "backbone_GJ", None)
    if override is None:
        return float(derived) if derived.ndim == 0 else derived
    ov = np.asarray(override)
    if ov.dtype == object:  # stacked params where some elements derive GJ and others set it
        unset = np.equal(ov, None)
        ov = np.where(unset, np.broadcast_to(derived, ov.shape), np.where(unset, 0.0, ov)).astype(float)
    ov = ov.astype(float)
    if not np.all(np.isfinite(ov)) or np.any(ov <= 0):
        raise ValueError(f"backbone_GJ = {override!r} N·mm² must be > 0")
    return float(ov) if ov.ndim == 0 else ov


# =============================================================================================
# state
# =============================================================================================


@dataclasses.dataclass(frozen=True)
class CosseratArmState:
    """Equilibrium of the Cosserat model, with the fields of
    :class:`~cj_envs.models.hybrid_arm.HybridArmState` (same names and meaning; every array
    carries the call's leading batch axes) plus the twist and the internal loads.

    ``curvatures`` are each unit's *mean* bending curvature ``(1/ℓ) ∫ (u_x, u_y) ds`` in its base
    disk's frame (for a constant-curvature unit, its curvature); the shape itself is in the
    frames. ``residual`` is the max |jump or end condition| in N·mm (forces times the disk
    spacing). ``converged``, ``residual``, ``iterations``, ``insertion`` are scalars and
    ``wrist`` a tuple for a single solve, arrays over the batch axes otherwise.
    """

    curvatures: np.ndarray  # (..., n, 2) rad/mm: mean (u_x, u_y) of each unit in its base disk's frame
    disk_frames: np.ndarray  # (..., n+1, 4, 4): disk 0 = base plate (moved by the insertion)
    tip_frame: np.ndarray  # (..., 4, 4) between the jaw tips, z = approach direction
    jaw_points: np.ndarray  # (..., 2, 3) the two jaw tips
    pitch_frame: np.ndarray  # (..., 4, 4) D-H frame after the pitch joint
    roll_frame: np.ndarray  # (..., 4, 4) D-H frame after the roll joint
    converged: Any  # bool, or (...,) bool
    residual: Any  # max |jump or end condition|, N·mm; float or (...,)
    iterations: Any  # Newton iterations (plus function calls of the fallback, if it ran)
    tensions: np.ndarray  # (..., m) N at the arm's base
    insertion: Any  # mm
    wrist: Any  # (pitch, roll, grip) rad: a tuple, or (..., 3)
    twists: np.ndarray  # (..., n) rad: ∫ u_z ds over each unit, the backbone's twist
    internal_loads: np.ndarray  # (..., n, 6) force N, moment N·mm at each unit's start, base-disk frame
    inverse_jacobian: np.ndarray | None = dataclasses.field(default=None, repr=False, compare=False)
    # (..., 6n, 6n) (∂(jump conditions)/∂(ℓ·force, moment))⁻¹ as last estimated: a warm start reuses it
    kinematics: str = "cosserat"

    def __len__(self) -> int:
        if np.ndim(self.converged) == 0:
            raise TypeError("a single CosseratArmState has no len()")
        return len(self.converged)

    @property
    def disk_positions(self) -> np.ndarray:
        """(..., n+1, 3) disk centres, mm (the paper's optical markers)."""
        return self.disk_frames[..., :3, 3]

    @property
    def disk_rotations(self) -> np.ndarray:
        """(..., n+1, 3, 3)."""
        return self.disk_frames[..., :3, :3]

    @property
    def tip_position(self) -> np.ndarray:
        """(..., 3) mm."""
        return self.tip_frame[..., :3, 3]

    @property
    def approach_direction(self) -> np.ndarray:
        """(..., 3) unit vector."""
        return self.tip_frame[..., :3, 2]

    @property
    def curvature_magnitudes(self) -> np.ndarray:
        """|mean bending curvature| of each unit, rad/mm, (..., n)."""
        return np.linalg.norm(self.curvatures, axis=-1)

    @property
    def bending_directions(self) -> np.ndarray:
        """Direction each unit bends towards (mean curvature), rad, in its base disk's frame, (..., n)."""
        return np.arctan2(-self.curvatures[..., 0], self.curvatures[..., 1])

    @property
    def total_twist(self) -> Any:
        """Twist of the backbone from base to distal disk, summed over the units, rad, (...,)."""
        return np.sum(self.twists, axis=-1)

    def state(self, i: int) -> CosseratArmState:
        """Element ``i`` of a batch along its first axis, as a single state."""
        if np.ndim(self.converged) == 0:
            raise TypeError("state(i) indexes a batch; this is a single state")
        wrist = np.asarray(self.wrist)[i]
        return CosseratArmState(
            curvatures=self.curvatures[i],
            disk_frames=self.disk_frames[i],
            tip_frame=self.tip_frame[i],
            jaw_points=self.jaw_points[i],
            pitch_frame=self.pitch_frame[i],
            roll_frame=self.roll_frame[i],
            converged=np.asarray(self.converged)[i] if wrist.ndim > 1 else bool(self.converged[i]),
            residual=np.asarray(self.residual)[i] if wrist.ndim > 1 else float(self.residual[i]),
            iterations=np.asarray(self.iterations)[i] if wrist.ndim > 1 else int(self.iterations[i]),
            tensions=self.tensions[i],
            insertion=np.asarray(self.insertion)[i] if wrist.ndim > 1 else float(self.insertion[i]),
            wrist=wrist if wrist.ndim > 1 else tuple(float(x) for x in wrist),
            twists=self.twists[i],
            internal_loads=self.internal_loads[i],
            inverse_jacobian=None if self.inverse_jacobian is None else self.inverse_jacobian[i],
        )


# =============================================================================================
# the problem: loads precomputed per element, residual batched
# =============================================================================================


_EZ = np.array([0.0, 0.0, 1.0])
_CROSS_EZ = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])  # w @ _CROSS_EZ = w × e_z
_HAT_MAP = np.array(
    [[0, 0, 0, 0, 0, -1, 0, 1, 0], [0, 0, 1, 0, 0, 0, -1, 0, 0], [0, -1, 0, 1, 0, 0, 0, 0, 0]], dtype=float
)  # w @ _HAT_MAP = ŵ, flattened row by row


def _hat(w: np.ndarray) -> np.ndarray:
    """ŵ (..., 3, 3), ŵ v = w × v."""
    return (w @ _HAT_MAP).reshape(w.shape[:-1] + (3, 3))


def _apply(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """M v over the last axes: (..., 3, 3) × (..., 3). (matmul is the faster one on a few
    vectors, einsum on thousands, where matmul's per-matrix overhead dominates.)"""
    if v.size > 3000:
        return np.einsum("...ij,...j->...i", M, v)
    return (M @ v[..., None])[..., 0]


def _exp_coefficients(theta_sq: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """a = sinθ/θ, b = (1 − cosθ)/θ² = 2 sin²(θ/2)/θ², c = (θ − sinθ)/θ³ of the SE(3) exponential.

    All three are formed without cancellation that matters: a and b are ratios of sines, and
    c, whose numerator cancels for small θ, only ever multiplies ŵ² (of size θ²), so its
    absolute error there is one rounding of θ. At θ = 0 they are returned as 0 (they then
    multiply zero)."""
    th = np.sqrt(theta_sq)
    safe = th + (th == 0.0)
    s = np.sin(th)
    half = np.sin(0.5 * th) / safe
    return s / safe, 2.0 * half * half, (th - s) / (safe * safe * safe)


def _se3_exp(w: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """exp of the twist (w, t) (rotation vector w, translation t; (..., 3) each) on SE(3):
    ``R = I + a ŵ + b ŵ²``, ``p = t + b w × t + c w × (w × t)``."""
    H = _hat(w)
    H2 = H @ H
    a, b, c = _exp_coefficients(np.sum(w * w, axis=-1, keepdims=True))
    a, b = a[..., None], b[..., None]
    R = np.eye(3) + a * H + b * H2
    t = np.broadcast_to(t, w.shape)
    p = t + b[..., 0] * _apply(H, t) + c * _apply(H2, t)
    return R, p


def _per_element(value: Any, B: int, trailing: tuple[int, ...], lead: tuple[int, ...]) -> np.ndarray:
    """``value`` (scalar, trailing-shaped, or with the batch's leading axes) as a (B, *trailing) array."""
    a = np.asarray(value, dtype=float)
    return np.array(np.broadcast_to(a, lead + trailing).reshape((B,) + trailing))  # a copy: callers write to it


class _Rod:
    """One batch of problems (B elements): stiffness, shaft routing and loads, precomputed; the
    residual takes unknowns with leading axes (B,) or (B, K) (the finite-difference columns)."""

    _PER_ELEMENT = (
        "ell", "kinv", "EI", "tensions", "holes", "disk_weight", "wrist_weight", "tip_force", "tip_couple",
        "tip_local", "centroid_local",
    )  # fmt: skip

    def __init__(
        self,
        params: HybridArmParams,
        lead: tuple[int, ...],
        tensions: np.ndarray,
        tip_load: np.ndarray | None,
        gravity: bool,
        wrist: np.ndarray,
        steps: int,
    ) -> None:
        n, m = params.n_units, params.n_shafts
        B = int(np.prod(lead, dtype=int))
        self.n, self.m, self.steps = n, m, steps
        self.in_unit = np.asarray(params.shaft_in_unit, dtype=float).T  # (n, m): routing is not randomized
        self.ell = _per_element(params.disk_spacing, B, (), lead)
        EI = _per_element(params.unit_EI, B, (n,), lead)
        GJ = _per_element(torsional_stiffness(params), B, (), lead)
        self.EI = EI
        self.kinv = 1.0 / np.stack([EI, EI, np.broadcast_to(GJ[:, None], (B, n))], axis=-1)  # (B, n, 3)
        self.tensions = _per_element(tensions, B, (m,), lead)
        self.holes = _per_element(params.hole_offsets, B, (m, 3), lead)
        g = 1e-3 * _per_element(params.gravity_accel, B, (), lead) * float(bool(gravity))  # N per g
        masses = _per_element(params.disk_point_masses, B, (n + 1,), lead)
        self.disk_weight = g[:, None] * masses[:, 1:]  # (B, n) N, along −y
        self.wrist_weight = g * _per_element(params.wrist_mass, B, (), lead)
        load = np.zeros((B, 6)) if tip_load is None else _per_element(tip_load, B, (6,), lead)
        load[:, 1] -= g * _per_element(params.payload_mass, B, (), lead)  # the payload: a constant tip force
        self.tip_force, self.tip_couple = load[:, :3].copy(), load[:, 3:].copy()
        w = _per_element(wrist, B, (3,), lead)
        local = wrist_kinematics(np.eye(4), params, w[:, 0], w[:, 1], w[:, 2])  # rigid on the distal disk
        self.tip_local = _per_element(local["tip_frame"][..., :3, 3], B, (3,), (B,))
        self.centroid_local = _per_element(local["wrist_centroid"], B, (3,), (B,))

    def take(self, idx: np.ndarray, columns: bool = False) -> _Rod:
        """The sub-batch ``idx`` (sorted, unique); with ``columns`` every per-element array gets a
        broadcast axis after the batch axis (for unknowns of shape (b, K, n, 6))."""
        if not columns and len(idx) == len(self.ell):
            return self
        sub = object.__new__(_Rod)
        sub.__dict__.update(self.__dict__)
        for name in self._PER_ELEMENT:
            a = getattr(self, name)[idx]
            setattr(sub, name, a[:, None] if columns else a)
        return sub

    # --- kinematics -------------------------------------------------------------------------
    def integrate(self, y: np.ndarray, energy: bool = False) -> tuple[np.ndarray, ...]:
        """Every unit from its start loads ``y`` (..., n, 6) = (ℓ·n, m) in its base frame: the unit
        rotation (..., n, 3, 3), end point (..., n, 3), the internal force (..., n, 3), the moment
        at the unit's end about its end point (..., n, 3), all in the base frame, and ∫u ds
        (..., n, 3) in the body frame; with ``energy``, also each unit's elastic energy
        ∫ ½ uᵀK u ds (..., n), N·mm, by the same quadrature.

        ``steps`` steps of the fourth-order Runge-Kutta-Munthe-Kaas method on SE(3) (the frame
        g = (R, p) obeys g' = g ξ̂ with the twist ξ = (u, e_z)), in the form with two brackets
        (Iserles, Munthe-Kaas, Nørsett & Zanna 2000, for right trivialization). Each step is one
        exponential of a twist, so a unit of constant curvature and twist (a pure moment) is
        integrated exactly; the error comes only from the variation of u along the unit. Each
        step works in its own start frame, where the stage frames act on vectors by Rodrigues'
        formula."""
        ell = self.ell[..., None, None]
        force = y[..., :3] / ell
        m0 = y[..., 3:]
        h = ell / self.steps
        hk = h * self.kinv  # w = h·u = h K⁻¹ μ
        hez = h * _EZ  # (..., 1, 3): the translational part of every stage twist, h e_z
        R = p = None
        n_s, m_s = force, m0  # the loads in the current step's start frame, moment about its start
        total = np.zeros(y.shape[:-1] + (3,))
        stored = np.zeros(y.shape[:-1])
        for _ in range(self.steps):
            if R is not None:
                Rt = np.swapaxes(R, -1, -2)
                n_s = _apply(Rt, force)
                m_s = _apply(Rt, m0 + _apply(_hat(force), p))
            Ns = _hat(n_s)

            def stage(
                W: np.ndarray, T: np.ndarray, Ns: np.ndarray = Ns, m_s: np.ndarray = m_s
            ) -> tuple[np.ndarray, np.ndarray]:
                """h·u and the body-frame moment μ at the stage frame exp(W, T) of the step."""
                H = _hat(W)
                a, b, c = _exp_coefficients(np.sum(W * W, axis=-1, keepdims=True))
                HT = _apply(H, T)
                pe = T + b * HT + c * _apply(H, HT)
                mom = m_s + _apply(Ns, pe)
                Hm = _apply(H, mom)
                mu = mom - a * Hm + b * _apply(H, Hm)  # Re(W)ᵀ m
                return hk * mu, mu

            w1, mu1 = hk * m_s, m_s
            w2, mu2 = stage(0.5 * w1, 0.5 * hez)
            # the bracket of twists (w, t): [(w1, t1), (w2, t2)] = (w1 × w2, w1 × t2 − w2 × t1)
            H1 = _hat(w1)
            w3, mu3 = stage(0.5 * w2 + _apply(H1, w2) / 8.0, 0.5 * hez + ((w1 - w2) @ _CROSS_EZ) * h / 8.0)
            w4, mu4 = stage(w3, hez)
            if energy:  # ½ w·μ = h · ½ uᵀK u at each stage
                e = [np.sum(w * mu, axis=-1) for w, mu in ((w1, mu1), (w2, mu2), (w3, mu3), (w4, mu4))]
                stored = stored + (e[0] + 2.0 * (e[1] + e[2]) + e[3]) / 12.0
            ws = (w1 + 2.0 * (w2 + w3) + w4) / 6.0
            Re, pe = _se3_exp(ws + _apply(H1, w4) / 12.0, hez + ((w1 - w4) @ _CROSS_EZ) * h / 12.0)
            if R is None:
                R, p = Re, pe
            else:
                p = p + _apply(R, pe)
                R = R @ Re
            total = total + ws
        if energy:
            return R, p, force, m0 + _cross(force, p), total, stored
        return R, p, force, m0 + _cross(force, p), total

    def chain(self, R_unit: np.ndarray, p_unit: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Disk rotations (..., n+1, 3, 3) and centres (..., n+1, 3), base at the origin."""
        lead = R_unit.shape[:-3]
        R = np.empty(lead + (self.n + 1, 3, 3))
        p = np.empty(lead + (self.n + 1, 3))
        R[..., 0, :, :] = np.eye(3)
        p[..., 0, :] = 0.0
        for j in range(self.n):
            p[..., j + 1, :] = p[..., j, :] + _apply(R[..., j, :, :], p_unit[..., j, :])
            R[..., j + 1, :, :] = R[..., j, :, :] @ R_unit[..., j, :, :]
        return R, p

    def straight(self) -> tuple[np.ndarray, np.ndarray]:
        B = self.ell.shape[0]
        R = np.broadcast_to(np.eye(3), (B, self.n + 1, 3, 3))
        p = np.zeros((B, self.n + 1, 3))
        p[..., 2] = self.ell[:, None] * np.arange(self.n + 1)
        return R, p

    # --- loads and residual, in the disk frames -------------------------------------------------
    # The residual at disk j splits into a *local* part (the rod's elastic load at the end of unit
    # j, the shaft loads, which depend on units j and j+1 only, and the next unit's unknowns) and a
    # *global* part (gravity, wrist and tip loads: world vectors seen from the disk, which depend
    # on every unit up to j). The finite-difference Jacobian uses that split (see jacobian_fd).
    def chords(self, R_unit: np.ndarray, p_unit: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unit chord of each shaft over each unit (zero where the shaft does not run), in the
        unit's start frame and in its end frame: (..., n, m, 3) each."""
        hx, hy = self.holes[..., None, :, 0, None], self.holes[..., None, :, 1, None]  # holes lie in the disk plane
        start = R_unit[..., :, None, :, 0] * hx + R_unit[..., :, None, :, 1] * hy  # R_u h, (..., n, m, 3)
        start = start + p_unit[..., :, None, :] - self.holes[..., None, :, :]
        start = start * (self.in_unit[..., None] / np.sqrt(np.sum(start * start, axis=-1, keepdims=True)))
        end = np.einsum("...ki,...mk->...mi", R_unit, start)  # R_uᵀ (start-frame chord)
        return start, end

    def shaft_loads(self, d_in: np.ndarray, d_out: np.ndarray) -> np.ndarray:
        """(ℓ·force, moment) (..., 6) of the shafts on a disk, in its frame, from the unit chords
        of the unit ending there (d_in) and of the one starting there (d_out), (..., k, m, 3) each
        for k disks:
        ``T (d_out − d_in)`` at each hole."""
        shaft = self.tensions[..., None, :, None] * (d_out - d_in)  # (..., n, m, 3): one axis for the disks
        holes = np.broadcast_to(self.holes[..., None, :, :], shaft.shape)
        return np.concatenate(
            [self.ell[..., None, None] * shaft.sum(axis=-2), _cross(holes, shaft).sum(axis=-2)], axis=-1
        )

    def elastic(self, R_unit: np.ndarray, force: np.ndarray, m_end: np.ndarray) -> np.ndarray:
        """The rod's load at the end of each unit in the end disk's frame, (ℓ·force, moment) (..., n, 6)."""
        return np.concatenate(
            [self.ell[..., None, None] * np.einsum("...ki,...k->...i", R_unit, force),
             np.einsum("...ki,...k->...i", R_unit, m_end)], axis=-1,
        )  # fmt: skip

    def world_rotations(self, R_unit: np.ndarray) -> np.ndarray:
        """Disk rotations (..., n+1, 3, 3), disk 0 = identity."""
        R = np.empty(R_unit.shape[:-3] + (self.n + 1, 3, 3))
        R[..., 0, :, :] = np.eye(3)
        for j in range(self.n):
            R[..., j + 1, :, :] = R[..., j, :, :] @ R_unit[..., j, :, :]
        return R

    def global_loads(self, down: np.ndarray, tip_force: np.ndarray, tip_couple: np.ndarray) -> np.ndarray:
        """(ℓ·force, moment) (..., n, 6) of gravity and the tip load on disks 1..n in their frames,
        from −e_y (world) seen from each disk ``down`` (..., n, 3) and the tip force and couple
        seen from disk n (..., 3): the disks' weights at their centres, the wrist's at its
        centroid, the tip load at the jaw tip."""
        ell = self.ell[..., None]
        out = np.empty(down.shape[:-1] + (6,))
        out[..., :3] = (ell * self.disk_weight)[..., None] * down
        out[..., 3:] = 0.0
        wrist = self.wrist_weight[..., None] * down[..., -1, :]
        force = wrist + tip_force
        out[..., -1, :3] += ell * force
        out[..., -1, 3:] += _cross(np.broadcast_to(self.centroid_local, wrist.shape), wrist) + tip_couple
        out[..., -1, 3:] += _cross(np.broadcast_to(self.tip_local, tip_force.shape), tip_force)
        return out

    def _seen_from(self, R: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """−e_y in every disk's frame (..., n, 3), the tip force and couple in disk n's (..., 3)."""
        Rn = R[..., -1, :, :]
        return (
            -R[..., 1:, 1, :],  # R_jᵀ (−e_y) is minus the second row of R_j
            np.einsum("...ki,...k->...i", Rn, np.broadcast_to(self.tip_force, Rn.shape[:-1])),
            np.einsum("...ki,...k->...i", Rn, np.broadcast_to(self.tip_couple, Rn.shape[:-1])),
        )

    def disk_loads(self, R_unit: np.ndarray, p_unit: np.ndarray) -> np.ndarray:
        """Every load on disks 1..n, (ℓ·force, moment about the centre) (..., n, 6), in the disk frames."""
        start, end = self.chords(R_unit, p_unit)
        d_out = np.zeros_like(start)
        d_out[..., :-1, :, :] = start[..., 1:, :, :]
        R = self.world_rotations(R_unit)
        return self.shaft_loads(end, d_out) + self.global_loads(*self._seen_from(R))

    def residual(self, y: np.ndarray) -> np.ndarray:
        """Jump and end conditions (..., n, 6), N·mm, at disks 1..n in the disk frames:
        ``ℓ·(R_uᵀ n_j − F_j − n_{j+1})`` and ``R_uᵀ m_j⁻ − M_j − m_{j+1}``."""
        R_unit, p_unit, force, m_end, _ = self.integrate(y)
        out = self.elastic(R_unit, force, m_end) - self.disk_loads(R_unit, p_unit)
        out[..., :-1, :] -= y[..., 1:, :]
        return out

    def jacobian_fd(self, y: np.ndarray, step: float) -> np.ndarray:
        """Forward-difference Jacobian (b, 6n, 6n) of the residual at ``y`` (b, n, 6).

        Unknown k of unit j moves only unit j's shape, so the six perturbations of every unit are
        integrated in one call; the local part of the residual then changes at disks j−1 and j
        only, and the global part at disks ≥ j through one world rotation per column,
        ``Δ = R_j R_j'ᵀ`` (``R_j'`` the perturbed rotation of disk j): a perturbed disk i ≥ j
        sees a world vector v as ``R_iᵀ Δ v``."""
        b, n = y.shape[0], self.n
        N = 6 * n
        cols = self.take(np.arange(b), columns=True)  # per-element arrays broadcast over columns
        R_u, p_u, force, m_end, _ = self.integrate(y)
        Rp, pp, fp, mp, _ = cols.integrate(y[:, None] + step * np.eye(6)[None, :, None, :])  # (b, 6, n, ...)
        start, end = self.chords(R_u, p_u)
        start_p, end_p = cols.chords(Rp, pp)
        R = self.world_rotations(R_u)

        # local part, at disk j (unit j perturbed: its elastic load and incoming chords) ...
        out_next = np.zeros_like(start)
        out_next[..., :-1, :, :] = start[..., 1:, :, :]
        base_j = self.shaft_loads(end, out_next)  # (b, n, 6)
        d_j = cols.elastic(Rp, fp, mp) - self.elastic(R_u, force, m_end)[:, None]
        d_j -= cols.shaft_loads(end_p, out_next[:, None]) - base_j[:, None]  # (b, 6, n, 6)
        # ... and at disk j−1 (its outgoing chords; and the unknown itself, which enters there)
        d_prev = -(cols.shaft_loads(end[:, None, :-1], start_p[:, :, 1:]) - base_j[:, None, :-1])  # (b, 6, n−1, 6)
        d_prev -= step * np.eye(6)[None, :, None, :]
        delta = np.zeros((b, N, n, 6))
        c = np.arange(N)
        unit, comp = c // 6, c % 6
        delta[:, c, unit] = d_j[:, comp, unit]
        later = unit >= 1
        delta[:, c[later], unit[later] - 1] = d_prev[:, comp[later], unit[later] - 1]

        # global part: column (j, k) rotates the world as seen from disks ≥ j by Δ = R_j R_j'ᵀ
        Rj = R[:, 1:][:, unit]  # (b, N, 3, 3) the rotation of the column's disk j
        Rj_p = R[:, :-1][:, unit] @ Rp[:, comp, unit]  # R_{j−1} R_uj'
        world = np.stack([-np.eye(3)[1] * np.ones((b, 1)), self.tip_force, self.tip_couple], axis=1)  # (b, 3, 3)
        v = np.einsum("bckj,bvk->bcvj", Rj_p, world)
        v = np.einsum("bcij,bcvj->bcvi", Rj, v)  # Δ v = R_j R_j'ᵀ v for −e_y, the tip force and couple
        down_p = np.einsum("bnki,bck->bcni", R[:, 1:], v[:, :, 0])  # (b, N, n, 3)
        base_seen = self._seen_from(R)
        down_p = np.where((np.arange(1, n + 1)[None, :] >= unit[:, None] + 1)[None, :, :, None], down_p,
                          base_seen[0][:, None])  # fmt: skip
        Rn = R[:, -1]
        tip_p = np.einsum("bki,bck->bci", Rn, v[:, :, 1])
        couple_p = np.einsum("bki,bck->bci", Rn, v[:, :, 2])
        delta -= cols.global_loads(down_p, tip_p, couple_p) - self.global_loads(*base_seen)[:, None]
        return np.swapaxes(delta.reshape(b, N, N), -1, -2) / step

    def loads_from_shape(self, R: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The unknowns (..., n, 6) that balance the disk loads of the shape with disk rotations R
        (..., n+1, 3, 3) and centres p (..., n+1, 3) exactly: the internal load at each unit's
        start is the resultant of every load distal to it."""
        Rt = np.swapaxes(R[..., :-1, :, :], -1, -2)
        R_unit = Rt @ R[..., 1:, :, :]
        p_unit = np.einsum("...ij,...j->...i", Rt, p[..., 1:, :] - p[..., :-1, :])
        local = self.disk_loads(R_unit, p_unit)
        ell = self.ell[..., None, None]
        F = np.einsum("...ij,...j->...i", R[..., 1:, :, :], local[..., :3]) / ell  # world
        M = np.einsum("...ij,...j->...i", R[..., 1:, :, :], local[..., 3:])
        Fs = np.flip(np.cumsum(np.flip(F, -2), axis=-2), -2)
        Ms = np.flip(np.cumsum(np.flip(M + _cross(p[..., 1:, :], F), -2), axis=-2), -2) - _cross(p[..., :-1, :], Fs)
        f_loc = np.einsum("...ij,...j->...i", Rt, Fs)
        m_loc = np.einsum("...ij,...j->...i", Rt, Ms)
        return np.concatenate([ell * f_loc, m_loc], axis=-1)

    def energy(self, y: np.ndarray) -> np.ndarray:
        """Total potential energy (...,) N·mm of the shape the unknowns ``y`` give: the rod's
        elastic energy ``∫ ½ uᵀK u ds`` + ``Σ_s T_s L_s`` (shaft lengths along the chords) + the
        weights' ``Σ m g y`` − the tip force's work (a tip couple has no potential and is left
        out), the functional of :func:`cj_envs.models.hybrid_arm.potential_energy`."""
        R_unit, p_unit, _, _, _, elastic = self.integrate(y, energy=True)
        R, p = self.chain(R_unit, p_unit)
        hx, hy = self.holes[..., None, :, 0, None], self.holes[..., None, :, 1, None]
        chord = R_unit[..., :, None, :, 0] * hx + R_unit[..., :, None, :, 1] * hy
        chord = chord + p_unit[..., :, None, :] - self.holes[..., None, :, :]
        lengths = np.sum(np.sqrt(np.sum(chord * chord, axis=-1)) * self.in_unit, axis=-2)  # (..., m)
        Rn, pn = R[..., -1, :, :], p[..., -1, :]
        centroid = pn + _apply(Rn, np.broadcast_to(self.centroid_local, pn.shape))
        tip = pn + _apply(Rn, np.broadcast_to(self.tip_local, pn.shape))
        return (
            np.sum(elastic, axis=-1)
            + np.sum(self.tensions * lengths, axis=-1)
            + np.sum(self.disk_weight * p[..., 1:, 1], axis=-1)
            + self.wrist_weight * centroid[..., 1]
            - np.sum(self.tip_force * tip, axis=-1)
        )

    def step_limit(self, dy: np.ndarray) -> np.ndarray:
        """Factor (b,) that keeps each unit's implied change of bending within _MAX_BEND_STEP rad."""
        ell = self.ell[:, None]
        mag = np.abs(dy).reshape(dy.shape[0], self.n, 6)
        bend = (mag[..., :3].max(-1) + mag[..., 3:].max(-1)) * ell / self.EI  # (b, n) rad
        big = bend.max(-1)
        return np.where(big > _MAX_BEND_STEP, _MAX_BEND_STEP / np.maximum(big, 1e-300), 1.0)


# =============================================================================================
# Newton, batched with per-element masks
# =============================================================================================


def _fd_jacobian(rod: _Rod, y: np.ndarray, r: np.ndarray) -> np.ndarray:
    """(b, N, N) forward differences of the residual at ``y`` (b, N) (``r`` is not needed: the
    columns are formed as differences directly, see :meth:`_Rod.jacobian_fd`)."""
    del r
    return rod.jacobian_fd(y.reshape(y.shape[0], -1, 6), _FD_STEP)


def _inverse(J: np.ndarray) -> np.ndarray:
    """Batched J⁻¹; an element whose J is singular gets its pseudo-inverse (least-squares steps)."""
    try:
        return np.linalg.inv(J)
    except np.linalg.LinAlgError:
        return np.stack([np.linalg.pinv(j) for j in J])


def _matvec(H: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("bij,bj->bi", H, v)


def _norm(r: np.ndarray) -> np.ndarray:
    out = np.sqrt(np.sum(r * r, axis=-1))
    return np.where(np.isfinite(out), out, np.inf)


def _maxabs(r: np.ndarray) -> np.ndarray:
    out = np.max(np.abs(r), axis=-1)
    return np.where(np.isfinite(out), out, np.inf)


def _broyden(H: np.ndarray, dr: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Broyden's ("good") rank-one update of inverse Jacobians H (b, N, N) after steps s that
    changed the residual by dr: the Sherman-Morrison form of ``J += (dr − J s) sᵀ / sᵀs``."""
    Hdr = _matvec(H, dr)
    sH = np.einsum("bi,bij->bj", s, H)
    den = np.sum(s * Hdr, axis=-1)
    ok = np.abs(den) > 1e-12 * np.sqrt(np.sum(s * s, axis=-1) * np.sum(Hdr * Hdr, axis=-1))
    scale = np.where(ok, 1.0 / np.where(ok, den, 1.0), 0.0)  # no update where it would be singular
    return H + ((s - Hdr) * scale[:, None])[:, :, None] * sH[:, None, :]


def _newton(
    rod: _Rod, y: np.ndarray, tol: float, max_iter: int, jac: np.ndarray, have_jac: np.ndarray
) -> tuple[np.ndarray, ...]:
    """Batched quasi-Newton on the flattened residual (B, N), carrying inverse Jacobians ``jac``
    (B, N, N). An element with an estimate first tries the step with it (kept when |r| halves,
    then Broyden-updated); otherwise, or when that fails, it gets a fresh finite-difference
    Jacobian and a backtracking line search. An element whose line search fails stops
    (``stalled``); one below ``tol`` stops too."""
    B = y.shape[0]
    N = 6 * rod.n
    y = y.reshape(B, N).copy()
    r = rod.residual(y.reshape(B, rod.n, 6)).reshape(B, N)
    res = _maxabs(r)
    iters = np.zeros(B, dtype=int)
    stalled = ~np.isfinite(res)
    jac = jac.copy()
    have = have_jac.copy()

    def evaluate(idx: np.ndarray, yy: np.ndarray) -> np.ndarray:
        return rod.take(idx).residual(yy.reshape(len(idx), rod.n, 6)).reshape(len(idx), N)

    for _ in range(max_iter):
        active = (res > tol) & ~stalled
        if not active.any():
            break
        iters[active] += 1
        idx = np.flatnonzero(active)
        need = idx[~have[idx]]
        trial = idx[have[idx]]
        if trial.size:
            sub = rod.take(trial)
            dy = -_matvec(jac[trial], r[trial])
            dy *= sub.step_limit(dy)[:, None]
            rn = evaluate(trial, y[trial] + dy)
            ok = _norm(rn) < _BROYDEN_ACCEPT * _norm(r[trial])
            acc = trial[ok]
            jac[acc] = _broyden(jac[acc], rn[ok] - r[acc], dy[ok])
            y[acc] += dy[ok]
            r[acc] = rn[ok]
            res[acc] = _maxabs(rn[ok])
            need = np.concatenate([need, trial[~ok]])
        if not need.size:
            continue
        need.sort()
        J = _inverse(_fd_jacobian(rod.take(need), y[need], r[need]))
        dy = -_matvec(J, r[need])
        dy = np.where(np.isfinite(dy), dy, 0.0)
        dy *= rod.take(need).step_limit(dy)[:, None]
        norm0 = _norm(r[need])
        alpha = np.ones(len(need))
        pending = np.ones(len(need), dtype=bool)
        rn_all = r[need].copy()
        while True:
            sel = np.flatnonzero(pending & (alpha >= 1.0 / 1024))
            if not sel.size:
                break
            rn = evaluate(need[sel], y[need[sel]] + alpha[sel, None] * dy[sel])
            ok = _norm(rn) < (1.0 - 1e-4 * alpha[sel]) * norm0[sel]
            rn_all[sel[ok]] = rn[ok]
            pending[sel[ok]] = False
            alpha[sel[~ok]] /= 2.0
        moved = ~pending
        s = alpha[moved, None] * dy[moved]
        J[moved] = _broyden(J[moved], rn_all[moved] - r[need[moved]], s)
        jac[need] = J
        have[need] = True
        ok_idx = need[moved]
        y[ok_idx] += s
        r[ok_idx] = rn_all[moved]
        res[ok_idx] = _maxabs(rn_all[moved])
        stalled[need[pending]] = True
    return y, r, res, iters, jac, have


def _fallback(rod: _Rod, y: np.ndarray, res: np.ndarray, iters: np.ndarray, tol: float) -> None:
    """MINPACK's hybrid method, element by element, for those Newton left above ``tol``
    (updates y, res and iters in place where it does better)."""
    N = 6 * rod.n
    for i in np.flatnonzero(res > tol):
        sub = rod.take(np.array([i]))

        def fun(x: np.ndarray, sub: _Rod = sub) -> np.ndarray:
            return sub.residual(x.reshape(1, rod.n, 6)).reshape(N)

        def jac(x: np.ndarray, sub: _Rod = sub) -> np.ndarray:
            return _fd_jacobian(sub, x[None], fun(x)[None])[0]

        sol = optimize.root(fun, y[i], method="hybr", jac=jac, options={"xtol": 1e-14, "maxfev": 200})
        r = fun(sol.x)
        best = float(_maxabs(r[None])[0])
        if best < res[i]:
            y[i], res[i] = sol.x, best
        iters[i] += int(sol.nfev)


# =============================================================================================
# public functions
# =============================================================================================


def _check_inputs(
    tensions: Any, params: HybridArmParams, tip_load: Any, insertion: Any, wrist: Any
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray, np.ndarray, tuple[int, ...]]:
    t = np.asarray(tensions, dtype=float)
    m = params.n_shafts
    if t.ndim == 0 or t.shape[-1] != m:
        raise ValueError(f"tensions must have {m} entries (shafts {params.shaft_labels}), got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"tensions {tensions!r} are not finite")
    if np.any(t < 0):
        raise ValueError(f"tensions {tensions!r} N: a shaft can only pull (every tension must be >= 0)")
    load = None
    if tip_load is not None:
        load = np.asarray(tip_load, dtype=float)
        if load.ndim == 0 or load.shape[-1] not in (3, 6):
            raise ValueError(f"tip_load must be a force (3,) N or force+couple (6,) N and N·mm, got {load.shape}")
        if not np.all(np.isfinite(load)):
            raise ValueError(f"tip_load {tip_load!r} is not finite")
        if load.shape[-1] == 3:
            load = np.concatenate([load, np.zeros_like(load)], axis=-1)
    ins = np.asarray(insertion, dtype=float)
    if not np.all(np.isfinite(ins)) or np.any(ins < 0.0) or np.any(ins > params.insertion_max):
        raise ValueError(f"insertion = {insertion!r} mm is outside [0, {params.insertion_max}]")
    w = np.asarray(wrist, dtype=float)
    if w.ndim == 0 or w.shape[-1] != 3:
        raise ValueError(f"wrist must be (pitch, roll, grip) in rad, shape (..., 3), got {w.shape}")
    params.check_wrist(w[..., 0], w[..., 1], w[..., 2])
    shapes = [t.shape[:-1], ins.shape, w.shape[:-1]] + ([] if load is None else [load.shape[:-1]])
    params_lead = np.shape(params.unit_EI)[:-1]  # (N,) for stacked params
    try:
        lead = np.broadcast_shapes(*shapes, params_lead)
    except ValueError as err:
        raise ValueError(f"batch shapes do not broadcast: {shapes} and params {params_lead}") from err
    return t, load, ins, w, lead


def _initial(
    rod: _Rod, guess: Any, lead: tuple[int, ...], params: HybridArmParams, inverse_jacobian: Any = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    B, n, N = rod.ell.shape[0], rod.n, 6 * rod.n
    jac = np.zeros((B, N, N))
    have = np.zeros(B, dtype=bool)
    if guess is None:
        return rod.loads_from_shape(*rod.straight()), jac, have
    H = inverse_jacobian
    if H is None and isinstance(guess, CosseratArmState):
        H = guess.inverse_jacobian
    if H is not None and np.shape(H)[-2:] == (N, N):
        try:
            jac = _per_element(H, B, (N, N), lead)
        except ValueError:
            pass
        have = np.any(jac != 0.0, axis=(-2, -1)) & np.all(np.isfinite(jac), axis=(-2, -1))
    if hasattr(guess, "disk_frames"):  # a previous state of either model: the loads that balance its shape
        frames = np.asarray(guess.disk_frames, dtype=float)
        if frames.shape[-3:] != (n + 1, 4, 4):
            raise ValueError(f"guess disk_frames must have shape (..., {n + 1}, 4, 4), got {frames.shape}")
        R = _per_element(frames[..., :3, :3], B, (n + 1, 3, 3), lead)
        p = _per_element(frames[..., :3, 3] - frames[..., :1, :3, 3], B, (n + 1, 3), lead)
        return rod.loads_from_shape(R, p), jac, have
    loads = np.asarray(guess, dtype=float)
    if loads.shape[-2:] == (n, 2):  # PCC curvatures (rad/mm): the loads that balance that PCC shape
        if not np.all(np.isfinite(loads)):
            raise ValueError("guess curvatures are not finite")
        frames = forward_kinematics(_per_element(loads, B, (n, 2), lead), params)["disk_frames"]
        return rod.loads_from_shape(frames[..., :3, :3], frames[..., :3, 3]), jac, have
    if loads.shape[-2:] != (n, 6):
        raise ValueError(f"guess internal loads must have shape (..., {n}, 6) (N, N·mm), got {loads.shape}")
    if not np.all(np.isfinite(loads)):
        raise ValueError("guess internal loads are not finite")
    loads = _per_element(loads, B, (n, 6), lead)
    y = loads.copy()
    y[..., :3] *= rod.ell[:, None, None]
    return y, jac, have


def _rod_at(internal_loads: Any, tensions: Any, params: HybridArmParams, tip_load: Any, gravity: bool,
            wrist: Any, steps_per_unit: int) -> tuple[_Rod, np.ndarray, tuple[int, ...]]:
    """The rod problem and its unknowns (B, n, 6) (ℓ·force, moment) for given internal loads."""
    t, load, _, w, lead = _check_inputs(tensions, params, tip_load, 0.0, wrist)
    loads = np.asarray(internal_loads, dtype=float)
    n = params.n_units
    if loads.shape[-2:] != (n, 6):
        raise ValueError(f"internal_loads must have shape (..., {n}, 6), got {loads.shape}")
    lead = np.broadcast_shapes(lead, loads.shape[:-2])
    rod = _Rod(params, lead, t, load, bool(gravity), w, int(steps_per_unit))
    y = _per_element(loads, rod.ell.shape[0], (n, 6), lead)  # a copy
    y[..., :3] *= rod.ell[:, None, None]
    return rod, y, lead


def cosserat_residual(
    internal_loads: Any,
    tensions: Any,
    params: HybridArmParams,
    *,
    tip_load: Any = None,
    gravity: bool = True,
    wrist: Any = (0.0, 0.0, 0.0),
    steps_per_unit: int = DEFAULT_STEPS_PER_UNIT,
) -> np.ndarray:
    """Jump and end conditions (..., n, 6) in N·mm for internal loads (..., n, 6) at the units'
    starts (force N, moment N·mm, each in its unit's base-disk frame); zero at equilibrium.

    Entry j is ``ℓ·[R_jᵀ(n_j⁻ − F_j) − n_{j+1}]`` and ``R_jᵀ(m_j⁻ − M_j) − m_{j+1}`` in disk j's
    frame (``n_j⁻, m_j⁻`` the rod's load at the end of unit j, ``F_j, M_j`` the disk's load,
    ``n_{n+1} = m_{n+1} = 0``).
    """
    rod, y, lead = _rod_at(internal_loads, tensions, params, tip_load, gravity, wrist, steps_per_unit)
    return rod.residual(y).reshape(lead + (params.n_units, 6))


def cosserat_potential_energy(
    internal_loads: Any,
    tensions: Any,
    params: HybridArmParams,
    *,
    tip_load: Any = None,
    gravity: bool = True,
    wrist: Any = (0.0, 0.0, 0.0),
    steps_per_unit: int = DEFAULT_STEPS_PER_UNIT,
) -> np.ndarray:
    """Total potential energy (...,) in N·mm of the shape that internal loads (..., n, 6) give
    (as in :func:`cosserat_residual`): ``∫ ½ uᵀK u ds + Σ_s T_s L_s + Σ m g y − F·x_tip``.

    The same functional as :func:`cj_envs.models.hybrid_arm.potential_energy` (which evaluates
    it on PCC shapes, whose twist is zero), so the two models' equilibria can be compared by
    it: the PCC shapes are a subset of the rod's, so a stable Cosserat equilibrium has at most
    the PCC equilibrium's energy.
    """
    rod, y, lead = _rod_at(internal_loads, tensions, params, tip_load, gravity, wrist, steps_per_unit)
    return rod.energy(y).reshape(lead)


def solve_statics_cosserat(
    tensions: Any,
    params: HybridArmParams | None = None,
    *,
    tip_load: Any = None,
    gravity: bool = True,
    insertion: Any = 0.0,
    wrist: Any = (0.0, 0.0, 0.0),
    guess: Any = None,
    tol: float = DEFAULT_TOL,
    max_iter: int = 50,
    steps_per_unit: int = DEFAULT_STEPS_PER_UNIT,
    inverse_jacobian: Any = None,
) -> CosseratArmState:
    """Equilibrium shape of the arm as a Kirchhoff rod that bends and twists (module docstring).

    Parameters as for :func:`cj_envs.models.hybrid_arm.solve_statics`, batched over leading axes:
    tensions (..., m) N at the arm's base; tip_load (..., 3 | 6) N / N·mm in the world frame at
    the jaw tip; insertion (...,) mm; wrist (..., 3) rad; params a :class:`HybridArmParams` or a
    ``stack_params`` of them (leading axis (N,)). ``guess``: a previous state of either model
    (the loads that balance its shape under this actuation; a Cosserat state's inverse Jacobian
    too), PCC curvatures (..., n, 2) rad/mm (the loads that balance that PCC shape), or internal
    loads (..., n, 6) N, N·mm; default: the loads balancing the straight arm.
    ``tol``: max |jump condition|, N·mm. ``steps_per_unit``: RK4 steps per unit.
    ``inverse_jacobian``: (..., 6n, 6n) estimates to start from (elements with non-finite or
    all-zero entries: none), instead of a Cosserat guess's own.

    Returns a :class:`CosseratArmState` with the call's leading axes (scalars ``converged``,
    ``residual``, ``iterations`` for a single solve). Elements that do not converge hold the
    finite iterate with the smallest residual they reached -- never NaN.
    """
    params = HybridArmParams() if params is None else params
    if not tol > 0:
        raise ValueError(f"tol = {tol!r} must be > 0 (N·mm)")
    if int(steps_per_unit) < 1:
        raise ValueError(f"steps_per_unit = {steps_per_unit!r} must be >= 1")
    t, load, ins, w, lead = _check_inputs(tensions, params, tip_load, insertion, wrist)
    rod = _Rod(params, lead, t, load, bool(gravity), w, int(steps_per_unit))
    n, B = params.n_units, rod.ell.shape[0]
    y0, jac0, have0 = _initial(rod, guess, lead, params, inverse_jacobian)
    y, _, res, iters, jac, _ = _newton(rod, y0, tol, int(max_iter), jac0, have0)
    if np.any(res > tol):
        _fallback(rod, y, res, iters, tol)
    y = y.reshape(B, n, 6)

    R_unit, p_unit, _, _, wsum = rod.integrate(y)
    R, p = rod.chain(R_unit, p_unit)
    base = _per_element(ins, B, (), lead) + _per_element(params.base_length, B, (), lead)  # the rigid base stretch
    p = p + base[:, None, None] * np.array([0.0, 0.0, 1.0])
    frames = np.zeros((B, n + 1, 4, 4))
    frames[..., :3, :3] = R
    frames[..., :3, 3] = p
    frames[..., 3, 3] = 1.0
    wk = _per_element(w, B, (3,), lead)
    wr = wrist_kinematics(frames[:, -1], params, wk[:, 0], wk[:, 1], wk[:, 2])
    loads = y.copy()
    loads[..., :3] /= rod.ell[:, None, None]

    def out(a: np.ndarray) -> np.ndarray:
        return a.reshape(lead + a.shape[1:])

    single = lead == ()
    return CosseratArmState(
        curvatures=out(wsum[..., :2] / rod.ell[:, None, None]),
        disk_frames=out(frames),
        tip_frame=out(wr["tip_frame"]),
        jaw_points=out(wr["jaw_points"]),
        pitch_frame=out(wr["pitch_frame"]),
        roll_frame=out(wr["roll_frame"]),
        converged=bool(res[0] <= tol) if single else out(res <= tol),
        residual=float(res[0]) if single else out(res),
        iterations=int(iters[0]) if single else out(iters),
        tensions=out(rod.tensions.copy()),
        insertion=float(ins) if single else out(_per_element(ins, B, (), lead)),
        wrist=tuple(float(x) for x in wk[0]) if single else out(wk),
        inverse_jacobian=out(jac),
        twists=out(wsum[..., 2].copy()),
        internal_loads=out(loads),
    )
