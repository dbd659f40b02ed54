"""Backends of the shaft-driven hybrid arm (system ``"hybrid_arm"``).

:class:`HybridArmBackend` is the protocol the reach envs talk to; :class:`AnalyticHybridArmBackend`
implements it with the quasi-static model :func:`cj_envs.models.hybrid_arm.solve_statics`.

The arm is quasi-static (the paper's is slow and light), so a control step sets a new
:class:`Actuation` and the backend solves the equilibrium it reaches, warm-started from the
previous one. The shaft tensions of an :class:`Actuation` are pulled at the motors (where the
paper's force sensors sit); the shaped guide tubes pass a tension-dependent share of them to
the arm's base, 10 → 6.96 N and 50 → 15.22 N as in the paper
(:func:`~cj_envs.models.hybrid_arm.transmitted_tension`).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Protocol

import numpy as np

from cj_envs.backends import Backend
from cj_envs.models._engines import check_threads
from cj_envs.models.hybrid_arm import (
    DEFAULT_TOL,
    KINEMATICS,
    HybridArmParams,
    HybridArmState,
    backbone_points,
    resolve_engine,
    solve_statics,
    transmitted_tension,
)

__all__ = ["Actuation", "HybridArmBackend", "AnalyticHybridArmBackend"]


@dataclasses.dataclass(frozen=True)
class Actuation:
    """Joint-space command of the arm: motor-side shaft tensions (N, order of
    ``params.shaft_labels``), wrist pitch, roll and grip (rad), insertion (mm)."""

    tensions: np.ndarray
    pitch: float = 0.0
    roll: float = 0.0
    grip: float = 0.0
    insertion: float = 0.0

    @classmethod
    def home(cls, params: HybridArmParams) -> Actuation:
        """Every shaft at the pretension, wrist straight, insertion 0."""
        return cls(np.full(params.n_shafts, params.pretension))

    @property
    def wrist(self) -> tuple[float, float, float]:
        return (float(self.pitch), float(self.roll), float(self.grip))


class HybridArmBackend(Backend, Protocol):
    """Physics of the hybrid arm as the env sees it (mm, N, rad, world frame)."""

    def reset(self, *, actuation: Actuation) -> None:
        """Solve the equilibrium of ``actuation`` from a straight start."""

    def step(self, command: Actuation) -> None:
        """Move to the equilibrium of ``command``; if the solver fails, keep the previous state."""

    def equilibrium(self, actuation: Actuation, *, warm_start: bool = True) -> HybridArmState:
        """The equilibrium ``actuation`` would give (the backend's state does not change);
        ``warm_start=False`` solves from straight, so the answer does not depend on history."""

    def actuation(self) -> Actuation:
        """The actuation of the current state."""

    def tip_frame(self) -> np.ndarray:
        """(4, 4) between the jaw tips; its z is the approach direction."""

    def tip_position(self) -> np.ndarray:
        """(3,) mm."""

    def approach_direction(self) -> np.ndarray:
        """(3,) unit vector."""

    def disk_positions(self) -> np.ndarray:
        """(n+1, 3) mm, disk 0 = the base plate (the paper's optical markers)."""

    def disk_frames(self) -> np.ndarray:
        """(n+1, 4, 4)."""

    def jaw_points(self) -> np.ndarray:
        """(2, 3) mm."""

    def backbone_points(self) -> np.ndarray:
        """(k, 3) mm, points along the backbone (for drawing)."""

    def base_tensions(self) -> np.ndarray:
        """(m,) N at the arm's base, after the guide tubes."""

    def converged(self) -> bool:
        """Whether the last solve (reset or step) converged."""

    def residual(self) -> float:
        """Max |equilibrium residual| of the last solve, N·mm."""


class AnalyticHybridArmBackend:
    """:func:`cj_envs.models.hybrid_arm.solve_statics` as a backend.

    Keyword arguments: ``gravity`` (True), ``tip_load`` (None: a force (3,) N or force and
    couple (6,) in the world frame, at the jaw tip), ``tol`` (the solver's, N·mm),
    ``max_iter`` and ``kinematics`` (``"pcc"``, the paper's model, default; or ``"cosserat"``,
    the rod that bends and twists: ``gym.make(ID, backend_kwargs={"kinematics": "cosserat"})``)
    and ``engine`` (``"auto"``, default: the compiled PCC solve when numba is installed, else
    ``"numpy"``; or ``"numpy"`` / ``"numba"``, see :func:`~cj_envs.models.hybrid_arm.solve_statics`;
    the engines agree to rounding, the Cosserat solve is numpy either way) and ``threads``
    (numba only, default 1: the native vector env's batch of ≥ 256 arms split over that many
    threads, the same bits; it pays on idle cores only; one arm is one problem, so the single
    env ignores it).
    """

    system = "hybrid_arm"
    name = "analytic"

    def __init__(self, params: HybridArmParams, *, gravity: bool = True, tip_load: Any = None,
                 tol: float = DEFAULT_TOL, max_iter: int = 50, kinematics: str = "pcc",
                 engine: str = "auto", threads: int = 1) -> None:
        if not isinstance(params, HybridArmParams):
            raise TypeError(f"expected HybridArmParams, got {type(params).__name__}")
        if not tol > 0:
            raise ValueError(f"tol must be > 0 (N·mm), got {tol!r}")
        if kinematics not in KINEMATICS:
            raise ValueError(f"backend_kwargs kinematics must be one of {KINEMATICS}, got {kinematics!r}")
        self.kinematics = kinematics
        #: "numpy" or "numba" (what ``engine`` resolved to)
        self.engine = resolve_engine(engine)
        #: threads a native vector env's batched solve may use (numba only)
        self.threads = check_threads(threads, self.engine, "backend_kwargs")
        self._params = params
        self.gravity = bool(gravity)
        self.tip_load = None if tip_load is None else np.asarray(tip_load, dtype=float)
        self.tol = float(tol)
        self.max_iter = int(max_iter)
        self.reset(actuation=Actuation.home(params))

    # --- Backend ------------------------------------------------------------------------
    @property
    def params(self) -> HybridArmParams:
        return self._params

    def set_params(self, params: HybridArmParams) -> None:
        if not isinstance(params, HybridArmParams):
            raise TypeError(f"expected HybridArmParams, got {type(params).__name__}")
        if params.n_units != self._params.n_units or params.n_shafts != self._params.n_shafts:
            raise ValueError("set_params must keep the number of disks and shafts (spaces depend on them)")
        self._params = params  # the current state stays a warm start for the next solve

    def reset(self, *, actuation: Actuation) -> None:
        self._actuation = actuation
        self._state = self._solve(actuation, None)
        self._converged = self._state.converged
        self._residual = self._state.residual

    def step(self, command: Actuation) -> None:
        state = self._solve(command, self._state)
        self._converged, self._residual = state.converged, state.residual
        if state.converged:
            self._actuation, self._state = command, state

    def equilibrium(self, actuation: Actuation, *, warm_start: bool = True) -> HybridArmState:
        return self._solve(actuation, self._state if warm_start else None)

    def _solve(self, actuation: Actuation, guess: HybridArmState | None) -> HybridArmState:
        return solve_statics(
            transmitted_tension(actuation.tensions, self._params), self._params, tip_load=self.tip_load,
            gravity=self.gravity, insertion=actuation.insertion, wrist=actuation.wrist, guess=guess, tol=self.tol,
            max_iter=self.max_iter, kinematics=self.kinematics, engine=self.engine,
        )

    # --- named quantities ---------------------------------------------------------------
    @property
    def state(self) -> HybridArmState:
        """The current equilibrium (read only)."""
        return self._state

    def actuation(self) -> Actuation:
        return self._actuation

    def tip_frame(self) -> np.ndarray:
        return self._state.tip_frame.copy()

    def tip_position(self) -> np.ndarray:
        return self._state.tip_frame[:3, 3].copy()

    def approach_direction(self) -> np.ndarray:
        return self._state.tip_frame[:3, 2].copy()

    def disk_positions(self) -> np.ndarray:
        return self._state.disk_frames[:, :3, 3].copy()

    def disk_frames(self) -> np.ndarray:
        return self._state.disk_frames.copy()

    def jaw_points(self) -> np.ndarray:
        return self._state.jaw_points.copy()

    def backbone_points(self) -> np.ndarray:
        return backbone_points(self._state.curvatures, self._params, insertion=self._state.insertion)

    def base_tensions(self) -> np.ndarray:
        return self._state.tensions.copy()

    def converged(self) -> bool:
        return bool(self._converged)

    def residual(self) -> float:
        return float(self._residual)
