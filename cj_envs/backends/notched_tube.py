"""Backends of the notched NiTi tube (system ``"notched_tube"``).

:class:`NotchedTubeBackend` is the protocol the tube envs talk to;
:class:`AnalyticNotchedTubeBackend` implements it with the quasi-static model of
:mod:`cj_envs.models.notched_tube` (large-deflection beams, wire friction with memory). Each
step is one equilibrium under the commanded wire pulls, warm-started from — and remembering
the friction state of — the previous one, so the tip is hysteretic in the pulls.

:class:`AnalyticNotchedTubeBatch` is the same physics for N tubes at once (the native vector
env's backend): one batched :func:`~cj_envs.models.notched_tube.solve_statics` per step, each
tube with its own params, convergence and failure. The single backend is that batch with
N = 1, so both run the same code.

``engine`` (``backend_kwargs={"engine": ...}`` of the envs) picks how the solve runs:
``"numpy"``, the reference implementation; ``"numba"``, the same solve as one compiled kernel
(``pip install 'cj_envs[fast]'``); ``"auto"`` (default), numba when it is installed. Both give
the same equilibria to within the solver tolerance (``tests/test_notched_tube_numba.py``).
``threads`` (numba only, default 1): a batch of at least 256 tubes is solved on that many of
numba's threads, with the same bits as one thread; it pays on idle cores only (a chunk whose
thread another process holds up delays the whole step).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from cj_envs.backends import Backend, BackendError
from cj_envs.models._engines import check_threads
from cj_envs.models.notched_tube import (
    NotchedTubeParams,
    NotchedTubeState,
    StaticsSetup,
    prepare_statics,
    resolve_engine,
    solve_statics,
)

__all__ = ["NotchedTubeBackend", "AnalyticNotchedTubeBackend", "AnalyticNotchedTubeBatch", "select_state"]


class NotchedTubeBackend(Backend, Protocol):
    """Physics of the notched tube, as the env sees it (model units: mm, N, rad)."""

    def reset(self, *, pull_history: Sequence[np.ndarray] = ()) -> None:
        """Unloaded at rest, then the pulls of ``pull_history`` applied in order (each (W,) N),
        which leaves the friction state they imply."""

    def step(self, command: np.ndarray) -> None:
        """Apply the wire pulls ``command`` (W,) N, quasi-statically, from the current state."""

    def tip_position(self) -> np.ndarray:
        """Tip position in the base frame (mm), (3,)."""

    def tip_from_rest(self, command: np.ndarray) -> np.ndarray:
        """Tip (mm, (3,)) of the tube pulled by ``command`` (W,) N from rest — the deforming
        branch — without touching the current state (for sampling reachable goals)."""

    def tip_pose(self) -> np.ndarray:
        """Tip frame in the base frame, (4, 4)."""

    def backbone(self) -> np.ndarray:
        """Centre-line points from the base to the tip (mm), (2n+2, 3)."""

    def wire_pulls(self) -> np.ndarray:
        """The pulls of the current equilibrium (N), (W,)."""

    def segment_tensions(self) -> np.ndarray:
        """Tension of each wire across each gap (N), (W, n)."""

    def bending_angles(self) -> np.ndarray:
        """Total bending of the x–z and y–z beams (rad), (2,)."""

    def converged(self) -> bool:
        """Whether the last step's equilibrium converged (if not, the state was kept)."""

    def solver_residual(self) -> float:
        """Fixed-point residual of the last solve (dimensionless)."""


_ROW_FIELDS = tuple(f.name for f in dataclasses.fields(NotchedTubeState) if f.name not in ("iterations", "branch"))


def select_state(take_new: np.ndarray, new: NotchedTubeState, old: NotchedTubeState) -> NotchedTubeState:
    """Per element of a batch (leading shape of ``take_new``), ``new`` where ``take_new`` else
    ``old`` — how a failed solve keeps its element's previous equilibrium."""
    take_new = np.asarray(take_new, dtype=bool)
    if take_new.all():
        return new
    if not take_new.any():
        return old
    fields: dict[str, Any] = {}
    for name in _ROW_FIELDS:
        a, b = getattr(new, name), getattr(old, name)
        mask = take_new.reshape(take_new.shape + (1,) * (a.ndim - take_new.ndim))
        fields[name] = np.where(mask, a, b)
    return NotchedTubeState(**fields, iterations=new.iterations, branch=new.branch)


def _write_rows(state: NotchedTubeState, idx: np.ndarray, rows: NotchedTubeState) -> None:
    for name in _ROW_FIELDS:
        getattr(state, name)[idx] = getattr(rows, name)


class AnalyticNotchedTubeBatch:
    """``n`` tubes of the model of :mod:`cj_envs.models.notched_tube`, stepped together.

    ``params`` is one params object for the whole batch: the nominal params (scalars, shared)
    or a :func:`~cj_envs.models._params.stack_params` batch with per-tube fields of shape
    ``(n,)``; ``tip_force`` (3,) N (base frame) acts at every tube's tip. Every query returns
    arrays with a leading axis of ``n``. A tube whose solve does not converge keeps its previous
    equilibrium (and pulls); :attr:`converged` says which. ``engine``: module docstring.
    """

    system = "notched_tube"
    name = "analytic"

    def __init__(self, params: NotchedTubeParams, n: int, *, tol: float = 1e-9, max_iter: int = 100,
                 tip_force=None, engine: str = "auto", threads: int = 1) -> None:
        #: "numpy" or "numba" (what ``engine`` resolved to)
        self.engine = resolve_engine(engine)
        #: numba threads a batch's solve may use (``threads`` of the module docstring)
        self.threads = check_threads(threads, self.engine, "backend_kwargs")
        if isinstance(tol, bool) or not isinstance(tol, (int, float, np.integer, np.floating)):
            raise TypeError(f"backend_kwargs tol must be a number (relative change of the tensions), got {tol!r}")
        if not (np.isfinite(tol) and tol > 0):
            raise ValueError(f"backend_kwargs tol must be finite and > 0, got {tol!r}")
        if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)):
            raise TypeError(f"backend_kwargs max_iter must be an integer, got {max_iter!r}")
        if max_iter < 1:
            raise ValueError(f"backend_kwargs max_iter must be >= 1, got {max_iter!r}")
        if isinstance(n, bool) or int(n) != n or n < 1:
            raise ValueError(f"n must be a positive integer, got {n!r}")
        self.tol = float(tol)
        self.max_iter = int(max_iter)
        #: constant force (3,) N in the base frame at the tip of every tube, or None
        if tip_force is not None:
            try:
                tip = np.asarray(tip_force, dtype=float)
            except (TypeError, ValueError):
                raise TypeError(f"backend_kwargs tip_force must be 3 numbers (N), got {tip_force!r}") from None
            if tip.shape != (3,):
                raise ValueError(f"backend_kwargs tip_force must be 3 numbers (N, base frame), got shape {tip.shape}")
            if not np.all(np.isfinite(tip)):
                raise ValueError(f"backend_kwargs tip_force must be finite (N), got {tip_force!r}")
        self.tip_force = None if tip_force is None else tip.copy()
        self.n = int(n)
        self._setups: dict[tuple[int, int], tuple[NotchedTubeParams, StaticsSetup]] = {}
        self.params = params
        self.n_wires = params.n_wires
        try:  # the first solve loads (or compiles) the numba kernel
            self.state = self._solve(np.zeros((self.n, self.n_wires)), params, None)
        except ImportError as exc:
            raise BackendError(f"backend 'analytic' of 'notched_tube': {exc}") from exc
        #: per tube: whether its last solve converged, and that solve's residual
        self.converged = np.ones(self.n, dtype=bool)
        self.residual = np.zeros(self.n)

    @property
    def params(self) -> NotchedTubeParams:
        """The params of the whole batch (nominal, or stacked per tube); the caller's to set."""
        return self._params

    @params.setter
    def params(self, params: NotchedTubeParams) -> None:
        self._params = params
        self._setups.clear()

    def _setup(self, params: NotchedTubeParams, rows: int) -> StaticsSetup:
        """The solve's setup of ``params`` for ``rows`` tubes, prepared once per params object
        (a step solves the same params every time; the entry keeps the object, so its id is
        not reused while cached)."""
        key = (id(params), rows)
        hit = self._setups.get(key)
        if hit is not None and hit[0] is params:
            return hit[1]
        if len(self._setups) >= 8:
            self._setups.clear()
        setup = prepare_statics(params, (rows,), self.tip_force)
        self._setups[key] = (params, setup)
        return setup

    def _solve(self, pulls, params, previous) -> NotchedTubeState:
        return solve_statics(pulls, params, previous, tol=self.tol, max_iter=self.max_iter, engine=self.engine,
                             setup=self._setup(params, pulls.shape[0]), threads=self.threads)

    def _pulls(self, command, rows: int) -> np.ndarray:
        pulls = np.asarray(command, dtype=float)
        if pulls.shape != (rows, self.n_wires):
            raise ValueError(f"wire pulls must have shape ({rows}, {self.n_wires}) N, got {pulls.shape}")
        return pulls

    def step(self, command: np.ndarray) -> None:
        """Apply the pulls ``command`` (n, W) N to every tube, from its current state."""
        new = self._solve(self._pulls(command, self.n), self.params, self.state)
        self.converged = np.asarray(new.converged, dtype=bool).copy()
        self.residual = np.asarray(new.residual, dtype=float).copy()
        self.state = select_state(self.converged, new, self.state)

    def reset(self, idx: np.ndarray, params: NotchedTubeParams, pull_history: Sequence[np.ndarray] = ()) -> None:
        """Tubes ``idx`` unloaded at rest under ``params`` (for those tubes: scalars or fields of
        shape ``(len(idx),)``), then the pulls of ``pull_history`` (each (len(idx), W) N) applied
        in order, each step keeping its tube's state where it does not converge. The batch's
        ``params`` are the caller's to update."""
        idx = np.asarray(idx, dtype=np.int64)
        k = idx.size
        sub = self._solve(np.zeros((k, self.n_wires)), params, None)
        converged, residual = np.ones(k, dtype=bool), np.zeros(k)
        for pulls in pull_history:
            new = self._solve(self._pulls(pulls, k), params, sub)
            converged = np.asarray(new.converged, dtype=bool)
            residual = np.asarray(new.residual, dtype=float)
            sub = select_state(converged, new, sub)
        _write_rows(self.state, idx, sub)
        self.converged[idx] = converged
        self.residual[idx] = residual

    def tip_from_rest(self, command: np.ndarray, params: NotchedTubeParams) -> np.ndarray:
        """Tips (k, 3) mm of tubes pulled by ``command`` (k, W) N from rest (deforming branch),
        under ``params`` for those k tubes; the batch's state is untouched."""
        pulls = np.asarray(command, dtype=float)
        return self._solve(self._pulls(pulls, pulls.shape[0]), params, None).tip_position.copy()


class OneTubeOfBatch:
    """The named queries of :class:`NotchedTubeBackend` read from element 0 of a batch
    (``self._batch``, with ``state`` and ``tip_from_rest``) under ``self._params``: shared by the
    single-env backends that are a batch of one (analytic, learned)."""

    _batch: Any
    _params: Any

    def tip_position(self) -> np.ndarray:
        return self._batch.state.tip_position[0].copy()

    def tip_from_rest(self, command: np.ndarray) -> np.ndarray:
        pulls = np.asarray(command, dtype=float).reshape(1, self._params.n_wires)
        return self._batch.tip_from_rest(pulls, self._params)[0]

    def tip_pose(self) -> np.ndarray:
        return self._batch.state.tip_pose[0].copy()

    def backbone(self) -> np.ndarray:
        return self._batch.state.backbone[0].copy()

    def wire_pulls(self) -> np.ndarray:
        return self._batch.state.wire_pull[0].copy()

    def segment_tensions(self) -> np.ndarray:
        return self._batch.state.segment_tension[0].copy()

    def bending_angles(self) -> np.ndarray:
        return self._batch.state.bending_angles[0].copy()


class AnalyticNotchedTubeBackend(OneTubeOfBatch):
    """The model of :mod:`cj_envs.models.notched_tube`, one equilibrium per step.

    ``tol``, ``max_iter``, ``tip_force`` ((3,) N, base frame, at the tip; the tube's weight
    and a payload come from the params) and ``engine`` (module docstring) go to
    :func:`~cj_envs.models.notched_tube.solve_statics`. A solve that does not converge leaves
    the previous equilibrium in place (and the pulls with it); :meth:`converged` reports it. It
    is :class:`AnalyticNotchedTubeBatch` with one tube.
    """

    system = "notched_tube"
    name = "analytic"

    def __init__(self, params: NotchedTubeParams, *, tol: float = 1e-9, max_iter: int = 100,
                 tip_force=None, engine: str = "auto", threads: int = 1) -> None:
        self._batch = AnalyticNotchedTubeBatch(params, 1, tol=tol, max_iter=max_iter, tip_force=tip_force,
                                               engine=engine, threads=threads)
        self.tol, self.max_iter, self.engine = self._batch.tol, self._batch.max_iter, self._batch.engine
        self._params = params
        self._residual = 0.0

    # --- Backend ------------------------------------------------------------------------
    @property
    def params(self) -> NotchedTubeParams:
        return self._params

    def set_params(self, params: NotchedTubeParams) -> None:
        if not isinstance(params, NotchedTubeParams):
            raise TypeError(f"expected NotchedTubeParams, got {type(params).__name__}")
        if params.n_wires != self._params.n_wires or params.n_beams != self._params.n_beams:
            raise ValueError("set_params must keep n_wires and n_beams (the env's spaces depend on them)")
        self._params = params
        self._batch.params = params

    def reset(self, *, pull_history: Sequence[np.ndarray] = ()) -> None:
        W = self._params.n_wires
        history = [np.asarray(p, dtype=float).reshape(1, W) for p in pull_history]
        self._batch.reset(np.zeros(1, dtype=np.int64), self._params, history)
        self._residual = float(self._batch.residual[0]) if history else 0.0

    def step(self, command: np.ndarray) -> None:
        self._batch.step(np.asarray(command, dtype=float).reshape(1, self._params.n_wires))
        self._residual = float(self._batch.residual[0])

    # --- named quantities ---------------------------------------------------------------
    @property
    def state(self) -> NotchedTubeState:
        """The raw equilibrium (read only), leading axis of one."""
        return self._batch.state


    def converged(self) -> bool:
        return bool(self._batch.converged[0])

    def solver_residual(self) -> float:
        return self._residual
