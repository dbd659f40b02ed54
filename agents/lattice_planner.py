"""A model-based planner for ``cj_envs/LatticeShape-v0``: the oracle an RL agent should approach.

It plans on the lattice model with the env's *nominal* params and executes in closed loop on
what the observation shows (zone phases and temperatures, segment bends, tendon state):

1. **Inverse kinematics.** The target in the observation (tip pose, tip position or the 21
   vertices) is matched by a bounded Levenberg–Marquardt fit of the three segment bends, run
   batched for every one of the 63 axis selections (3 starts each). A bend is bounded to the
   tendon's pulling direction (ω_i,1 and ω_i,3 positive, ω_i,2 negative) and to what one
   melted joint reaches at the actuator's stall force (at most π). The best fit gives, per bent segment,
   an axis and a bend.
2. **Cycles.** One melt/bend/solidify cycle per bent segment, proximal first. The tendon
   crosses each crease with one span, so bending one melted joint while the others are solid
   needs the tendon at ``L_flat − L(shape so far)``, whatever the silicone's stiffness.
3. **Execution** of each cycle: heat the segment's zone(s) (one for a diagonal, both for the
   transverse axis) with the tendon held where the last cycle left it, so the molten segment
   stays flat; pull to the planned displacement, keeping the zones molten with a bang-bang
   heater (below ``hold_temperature`` on); correct the pull from the observed bend
   (``max_corrections`` Newton steps on the moment arm); then switch the heaters off and hold
   the tendon until the zones have solidified. While a segment cools, the next one's zones are
   pre-heated to ``preheat_temperature`` (bang-bang, short of melting).

Only ``env.unwrapped.nominal_params`` and the observation are used (not the randomized params).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from cj_envs.models import fm_lattice as fl

__all__ = ["LatticePlanner", "LatticeCyclePlanner", "fit_bends"]

_SELECTIONS = np.array([c for c in itertools.product(range(4), repeat=3) if any(c)])
_PULL_SIGN = np.array([0.0, 1.0, -1.0, 1.0])  # the sign of a tendon-driven bend, per axis 0..3
_SCALE_MM = 60.0


def _features(goal: str, axes: np.ndarray, q: np.ndarray, params: fl.LatticeParams, normal_mm: float) -> np.ndarray:
    if goal == "vertices":
        v = fl.vertices(axes, q, params)
        return v.reshape(*v.shape[:-2], -1)
    tip = fl.tip_pose(axes, q, params)
    if goal == "tip_position":
        return tip[..., :3, 3]
    return np.concatenate([tip[..., :3, 3], normal_mm * tip[..., :3, 2]], axis=-1)


def fit_bends(
    target: np.ndarray, goal: str, params: fl.LatticeParams, *, normal_mm: float = 20.0, iters: int = 40,
    exact: float = 1e-6,
) -> tuple[np.ndarray, np.ndarray, float]:
    """(axes (3,), bends (3,) rad, residual mm) of the flat-sheet shape closest to ``target``.

    ``target``: goal features in mm (tip position + normal, tip position, or 21 × 3 vertices);
    the normal is weighted ``normal_mm`` per unit. Bounded Levenberg–Marquardt with a
    forward-difference Jacobian, batched over the 63 selections, from three starts; it stops
    early once some selection fits to ``exact`` mm.
    """
    target = np.array(target, dtype=float)
    if goal == "tip_pose":
        target[3:6] *= normal_mm
    # (at most π: a channel-routed crease has no geometric limit, and θ + 2π would fit as well)
    stall = {a: min(abs(fl.solve_tension((a, 0, 0), params.tendon_force_max, params).angles[0]), math.pi)
             for a in (1, 2, 3)}
    sign = _PULL_SIGN[_SELECTIONS]
    mag = np.vectorize(lambda a: stall.get(int(a), 0.0))(_SELECTIONS)
    lo, hi = np.minimum(0.0, sign * mag), np.maximum(0.0, sign * mag)

    def feats(q):
        return _features(goal, _SELECTIONS, q, params, normal_mm)

    best = (math.inf, None, None)
    h = 1e-6
    for frac in (0.25, 0.55, 0.9):
        q = sign * mag * frac
        lam = np.full(len(_SELECTIONS), 1e-2)
        r = feats(q) - target
        cost = np.sum(r * r, axis=-1)
        for _ in range(iters):
            J = np.stack([(feats(q + h * e) - target - r) / h for e in np.eye(3)], axis=-1)
            JtJ = np.einsum("sfi,sfj->sij", J, J)
            rhs = np.einsum("sfi,sf->si", J, r)
            damp = lam[:, None, None] * (np.einsum("sii->si", JtJ)[:, :, None] * np.eye(3) + 1e-9 * np.eye(3))
            dq = -np.linalg.solve(JtJ + damp + 1e-12 * np.eye(3), rhs[..., None])[..., 0]
            qn = np.clip(q + dq, lo, hi)
            rn = feats(qn) - target
            cn = np.sum(rn * rn, axis=-1)
            better = cn < cost
            q = np.where(better[:, None], qn, q)
            r = np.where(better[:, None], rn, r)
            cost = np.where(better, cn, cost)
            lam = np.clip(np.where(better, lam * 0.3, lam * 10.0), 1e-9, 1e9)
            if cost.min() < exact**2:
                break
        # at equal fit, fewer bent segments (fewer cycles) win
        score = cost + 1e-9 * np.sum(np.abs(q) > 1e-3, axis=-1)
        i = int(np.argmin(score))
        if score[i] < best[0]:
            best = (float(score[i]), _SELECTIONS[i].copy(), q[i].copy())
        if best[0] < exact**2 + 1e-8:
            break
    _, axes, bends = best
    bends = np.where(np.abs(bends) > 1e-3, bends, 0.0)
    axes = np.where(bends != 0.0, axes, 0)
    return axes, bends, float(math.sqrt(best[0]))


class LatticePlanner:
    """Plan bends on the model, then melt, pull, correct and freeze one segment per cycle."""

    name = "planner"

    def __init__(self, *, hold_temperature: float = 60.0, preheat_temperature: float = 55.0,
                 max_corrections: int = 5, bend_tolerance_rad: float = 0.002, normal_mm: float = 20.0) -> None:
        for key, v in (("hold_temperature", hold_temperature), ("preheat_temperature", preheat_temperature),
                       ("max_corrections", max_corrections), ("bend_tolerance_rad", bend_tolerance_rad),
                       ("normal_mm", normal_mm)):
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{key} must be finite and >= 0, got {v!r}")
        self.hold_temperature = float(hold_temperature)
        self.preheat_temperature = float(preheat_temperature)
        self.max_corrections = int(max_corrections)
        self.bend_tolerance_rad = float(bend_tolerance_rad)
        self.normal_mm = float(normal_mm)
        self.plan: list[tuple[int, int, float]] = []

    # --- planning -----------------------------------------------------------------------
    def reset(self, env: Any, obs: Any, info: Mapping[str, Any]) -> None:
        base = env.unwrapped
        if not hasattr(base, "obs_slices") or base.system != "lattice":
            raise ValueError("LatticePlanner drives cj_envs/LatticeShape envs")
        self.params: fl.LatticeParams = base.nominal_params
        self.slices = base.obs_slices
        self.goal = base.goal
        self.max_tendon_mm = base.max_tendon_mm
        self.action_mode = base.action_mode
        self.tendon_levels = base.tendon_levels
        p = self.params
        self._T_span = (p.T_ambient, p.T_full - p.T_ambient)
        target = np.array(obs[self.slices["goal"]], dtype=float)
        if self.goal == "tip_pose":
            target[:3] *= _SCALE_MM
        else:
            target *= _SCALE_MM
        axes, bends, self.fit_residual = fit_bends(target, self.goal, p, normal_mm=self.normal_mm)
        self.plan = [(i, int(axes[i]), float(bends[i])) for i in range(3) if axes[i] > 0]
        self.index = 0
        self.phase = "heat"
        self.command_mm = 0.0
        self.corrections = 0

    def _pull_for(self, seg: int, axis: int, bend: float) -> float:
        """How much the tendon shortens when segment ``seg`` bends by ``bend`` about ``axis``
        (mm). The tendon crosses each crease with one span, so it does not depend on the other
        segments: the increment of the pull of one cycle."""
        sel = np.zeros(3, dtype=np.int64)
        sel[seg] = axis
        q = np.zeros(3)
        q[seg] = bend
        return fl.tendon_length_flat(self.params) - float(fl.tendon_length(sel, q, self.params))

    def _arm(self, seg: int, axis: int, bend: float) -> float:
        """−∂L/∂θ of one crease at ``bend`` (mm/rad): the pull per radian of further bend."""
        sel = np.zeros(3, dtype=np.int64)
        sel[seg] = axis
        q = np.zeros(3)
        q[seg] = bend
        return -float(fl.tendon_jacobian(sel, q, self.params)[seg])

    # --- acting -------------------------------------------------------------------------
    def _encode(self, heaters: np.ndarray, tendon_mm: float) -> np.ndarray:
        d = float(np.clip(tendon_mm, 0.0, self.max_tendon_mm))
        if self.action_mode == "multidiscrete":
            level = int(round(d / self.max_tendon_mm * (self.tendon_levels - 1)))
            return np.concatenate([heaters.astype(np.int64), [level]])
        return np.concatenate([np.where(heaters > 0, 1.0, -1.0), [2.0 * d / self.max_tendon_mm - 1.0]]).astype(
            np.float32)

    def act(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=float)
        T = self._T_span[0] + obs[self.slices["temperature"]] * self._T_span[1]
        melted = obs[self.slices["melted"]] > 0.5
        axes_oh = obs[self.slices["axes"]].reshape(3, 3)
        compliant = np.where(axes_oh.max(axis=1) > 0.5, axes_oh.argmax(axis=1) + 1, 0)
        bends = obs[self.slices["bends"]] * math.pi
        actual_mm = float(obs[self.slices["tendon"]][1]) * self.max_tendon_mm
        heaters = np.zeros(fl.N_HEATERS)
        if self.index >= len(self.plan):  # all cycles done: heaters off, tendon held
            return self._encode(heaters, self.command_mm)
        seg, ax, b = self.plan[self.index]
        zones = self._zones(seg, ax)
        if self.phase == "heat":
            heaters[zones] = 1.0
            if compliant[seg] == ax and melted[zones].all():
                self.phase = "pull"
                # from where the tendon really is (the earlier segments are frozen), the pull of
                # this crease alone, plus what the silicone of a re-melted segment gives back
                self.command_mm = actual_mm + self._pull_for(seg, ax, b) - self._pull_for(seg, ax, bends[seg])
                self.corrections = 0
        elif self.phase == "pull":
            heaters[zones] = (T[zones] < self.hold_temperature).astype(float)
            err = b - bends[seg]
            if abs(err) > self.bend_tolerance_rad and self.corrections < self.max_corrections and compliant[seg] == ax:
                self.corrections += 1
                # Newton on the crease's moment arm, from the tendon's actual displacement
                self.command_mm = actual_mm + self._arm(seg, ax, bends[seg]) * err
            else:
                self.phase = "cool"
                self.command_mm = actual_mm  # hold exactly there (a stalled command would pull on)
        if self.phase == "cool":
            heaters[zones] = 0.0
            if not melted[zones].any():
                self.index += 1
                self.phase = "heat"
                if self.index < len(self.plan):
                    return self.act(obs)
        if self.phase == "cool" and self.index + 1 < len(self.plan):  # pre-heat the next segment
            nseg, nax, _ = self.plan[self.index + 1]
            nz = self._zones(nseg, nax)
            heaters[nz] = ((T[nz] < self.preheat_temperature) & ~melted[nz]).astype(float)
        return self._encode(heaters, self.command_mm)

    @staticmethod
    def _zones(seg: int, axis: int) -> np.ndarray:
        return np.array({1: [2 * seg], 2: [2 * seg + 1], 3: [2 * seg, 2 * seg + 1]}[axis])


class LatticeCyclePlanner(LatticePlanner):
    """:class:`LatticePlanner`'s plan for the cycle action modes (``action_mode="cycle"`` or
    ``"cycle_box"``, ``cj_envs/LatticeShapeCycles-v0``): one env step per planned cycle, proximal
    segment first, each pulling the tendon by the planned crease's own shortening from where the
    tendon is (open loop within a cycle: the env runs heat → pull → cool), then the stop/freeze
    action. No bend correction is possible inside a cycle, so it is the flat planner less its
    Newton steps."""

    name = "cycle_planner"

    def reset(self, env: Any, obs: Any, info: Mapping[str, Any]) -> None:
        super().reset(env, obs, info)
        if self.action_mode not in ("cycle", "cycle_box"):
            raise ValueError(f"LatticeCyclePlanner drives the cycle action modes, not {self.action_mode!r}")

    def act(self, obs: np.ndarray) -> np.ndarray:
        selection = np.zeros(3, dtype=np.int64)
        pull = 0.0
        if self.index < len(self.plan):
            seg, ax, b = self.plan[self.index]
            bends = np.asarray(obs, dtype=float)[self.slices["bends"]] * math.pi
            selection[seg] = ax
            pull = self._pull_for(seg, ax, b) - self._pull_for(seg, ax, bends[seg])
            self.index += 1
        pull = float(np.clip(pull, 0.0, self.max_tendon_mm))
        if self.action_mode == "cycle":
            return np.concatenate([selection, [int(round(pull / self.max_tendon_mm * (self.tendon_levels - 1)))]])
        # bin centres of the Box's axis entries, and the pull as a fraction of the tendon range
        return np.concatenate([selection / 2.0 - 0.75, [2.0 * pull / self.max_tendon_mm - 1.0]]).astype(np.float32)
