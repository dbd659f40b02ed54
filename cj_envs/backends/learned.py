"""Learned backends (``backend="learned"``): a trained estimator standing in for the analytic
model, for the hybrid arm, the notched tube, the helical joint and the two-joint series
(``pip install cj_envs[learn]``).

Each step is one forward pass of the network of a checkpoint (default: the one shipped in the
package data for the system; ``backend_kwargs={"checkpoint": PATH}`` for another) with the
actuation and the current params as inputs, on the CPU (``threads``, default 1, for torch;
``inference``: ``"auto"``, the default, runs numpy at small batches and torch above them,
``"torch"`` or ``"numpy"`` one of them always; :mod:`cj_envs.learned.inference`). The backends answer
the same named queries as the analytic ones, so the envs' spaces, observations and rewards are
unchanged; the batched classes serve the native vector envs with one forward pass for all N.

There is no solver: ``converged()`` is always True and the residual is 0. Outside the ranges of
the training data (actuations, or params fields beyond the ``wide`` preset) the estimate is an
extrapolation: the backend warns once (:class:`LearnedRangeWarning`) and ``out_of_range()``
says so for the current state (the envs put it in ``info["learned_out_of_range"]``).

* :class:`LearnedHybridArmBackend` — the MLP gives every disk's frame at insertion 0; the
  insertion translates it, the rigid wrist is exact kinematics on the last disk
  (:mod:`cj_envs.learned.arm`). Trained with gravity, without a tip load, PCC kinematics.
* :class:`LearnedNotchedTubeBatch` / :class:`LearnedNotchedTubeBackend` — a GRU whose state
  carries the friction memory along the path of pulls, from rest.
* :class:`LearnedHelicalBackend` / :class:`LearnedHelicalSeriesBackend` (and their batches) —
  an MLP from the signed cable-pair tensions and the params to the tip position, tip axis,
  bending angle(s) and compression(s); the slew-rate-limited drive, the yield ratios and the
  cable shortenings (the displacement mode's pull → tension solve) stay the closed form's.
  Trained without a tip load.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from cj_envs.backends.helical import (
    AnalyticHelicalBackend,
    AnalyticHelicalBatch,
    AnalyticHelicalSeriesBackend,
    AnalyticHelicalSeriesBatch,
)
from cj_envs.backends.notched_tube import OneTubeOfBatch
from cj_envs.learned.inference import Estimator
from cj_envs.learned.systems import get_system, param_matrix

__all__ = ["LearnedRangeWarning", "LearnedHybridArmBackend", "LearnedArmBatch", "LearnedNotchedTubeBatch",
           "LearnedNotchedTubeBackend", "LearnedTubeState", "LearnedHelicalBatch", "LearnedHelicalSeriesBatch",
           "LearnedHelicalBackend", "LearnedHelicalSeriesBackend"]


class LearnedRangeWarning(UserWarning):
    """A learned backend was asked for actuations or params outside its training ranges."""


class _RangeGuard:
    """Warns once per backend when inputs leave the training ranges; remembers the last verdict."""

    def __init__(self, estimator: Estimator, what: str) -> None:
        self.estimator = estimator
        self.what = what
        self.warned = False

    def check(self, actuation: np.ndarray, values: np.ndarray) -> np.ndarray:
        out, names = self.estimator.out_of_range(actuation, values)
        if out.any() and not self.warned:
            self.warned = True
            warnings.warn(f"{self.what}: {', '.join(names)} outside the training ranges of checkpoint "
                          f"{self.estimator.checkpoint['path']!r}; the estimate is an extrapolation "
                          f"(info['learned_out_of_range'])", LearnedRangeWarning, stacklevel=4)
        return out


#: the analytic solvers' settings: accepted (an env passes them through) and without effect
_SOLVER_KWARGS = ("tol", "max_iter", "engine")


def _no_analytic_kwargs(system: str, given: dict[str, Any], allowed: dict[str, Any]) -> None:
    """Refuse the analytic backend's kwargs the estimator was not trained for (naming them)."""
    for key, value in given.items():
        if key in _SOLVER_KWARGS:
            continue
        if key not in allowed:
            raise ValueError(f"backend 'learned' of {system!r} does not take backend_kwargs[{key!r}]; it takes "
                             f"'checkpoint', 'inference', 'threads' (and {sorted(allowed)} at their trained values)")
        ok = allowed[key]
        same = value is None if ok is None else (not isinstance(value, np.ndarray) and value == ok)
        if not same:
            raise ValueError(f"backend 'learned' of {system!r} was trained with {key}={ok!r}, got {value!r}; use "
                             f"backend='analytic' for it")


# =============================================================================================
# hybrid arm
# =============================================================================================


@dataclasses.dataclass(frozen=True)
class LearnedArmSolution:
    """Shapes of a batch of B arms as the learned estimator gives them (the fields the arm's
    vector env reads of :class:`~cj_envs.models.hybrid_arm.HybridArmStateBatch`)."""

    disk_frames: np.ndarray  # (B, n+1, 4, 4)
    tip_frame: np.ndarray  # (B, 4, 4)
    converged: np.ndarray  # (B,) True
    residual: np.ndarray  # (B,) 0
    out_of_range: np.ndarray  # (B,) bool
    curvatures: np.ndarray  # (B, n, 2) zeros: no solver to warm-start
    inverse_jacobian: np.ndarray  # (B, 0, 0): none

    @property
    def disk_positions(self) -> np.ndarray:
        return self.disk_frames[..., :3, 3]

    @property
    def tip_position(self) -> np.ndarray:
        return self.tip_frame[:, :3, 3]

    @property
    def approach_direction(self) -> np.ndarray:
        return self.tip_frame[:, :3, 2]


class LearnedArmBatch:
    """The arm's estimator for batches: :meth:`solve` gives B shapes in one forward pass."""

    def __init__(self, params: Any, *, checkpoint: str | os.PathLike | None = None, inference: str = "auto",
                 threads: int = 1) -> None:
        self.estimator = Estimator(checkpoint, system="hybrid_arm", params=params, engine=inference, threads=threads)
        self.spec = get_system("hybrid_arm")
        self.guard = _RangeGuard(self.estimator, "backend 'learned' of 'hybrid_arm'")
        self.nominal = params

    def solve(self, commands: np.ndarray, params: Any, values: np.ndarray | None = None) -> LearnedArmSolution:
        """Shapes of set points (B, m + 3): motor tensions (N), pitch, roll (rad), insertion (mm),
        under ``params`` (one, or stacked per row; ``values``: their :func:`param_matrix` rows,
        when the caller has them)."""
        from cj_envs.learned.arm import disk_frames, tip_local

        c = np.asarray(commands, dtype=float)
        B, m = c.shape[0], c.shape[1] - 3
        act = c[:, :m + 2]
        if values is None:
            values = param_matrix(params, self.estimator.fields, B)
        out = self.guard.check(act, values)
        y = self.estimator.predict(self.spec.features(act, values))
        frames = disk_frames(y, params, c[:, m + 2])
        tip = frames[:, -1] @ tip_local(c[:, m], c[:, m + 1], self.nominal)
        n = frames.shape[1] - 1
        return LearnedArmSolution(frames, tip, np.ones(B, dtype=bool), np.zeros(B), out, np.zeros((B, n, 2)),
                                  np.empty((B, 0, 0)))


def _rotation_log(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) of rotations (..., 3, 3)."""
    c = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(c)
    w = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], axis=-1)
    s = np.sin(angle)
    scale = np.where(s > 1e-9, angle / (2.0 * np.where(s > 1e-9, s, 1.0)), 0.5)
    return w * scale[..., None]


class LearnedHybridArmBackend:
    """The hybrid arm's learned estimator as a backend (module docstring).

    Keyword arguments: ``checkpoint`` (None: the shipped one), ``inference`` ("auto", "torch" or "numpy"),
    ``threads`` (1); the analytic backend's ``gravity`` (True), ``tip_load`` (None) and
    ``kinematics`` ("pcc") are accepted at the values the estimator was trained with only, its
    solver settings (``tol``, ``max_iter``, ``engine``) are accepted and have no effect.
    """

    system = "hybrid_arm"
    name = "learned"

    def __init__(self, params: Any, *, checkpoint: str | os.PathLike | None = None, inference: str = "auto",
                 threads: int = 1, **analytic: Any) -> None:
        from cj_envs.models.hybrid_arm import HybridArmParams

        if not isinstance(params, HybridArmParams):
            raise TypeError(f"expected HybridArmParams, got {type(params).__name__}")
        _no_analytic_kwargs(self.system, analytic, {"gravity": True, "tip_load": None, "kinematics": "pcc"})
        self.batch = LearnedArmBatch(params, checkpoint=checkpoint, inference=inference, threads=threads)
        self.estimator = self.batch.estimator
        self._params = params
        self._values = param_matrix(params, self.estimator.fields, 1)
        self.reset(actuation=_home(params))

    # --- Backend ------------------------------------------------------------------------
    @property
    def params(self) -> Any:
        return self._params

    def set_params(self, params: Any) -> None:
        from cj_envs.models.hybrid_arm import HybridArmParams

        if not isinstance(params, HybridArmParams):
            raise TypeError(f"expected HybridArmParams, got {type(params).__name__}")
        if params.n_units != self._params.n_units or params.n_shafts != self._params.n_shafts:
            raise ValueError("set_params must keep the number of disks and shafts (spaces depend on them)")
        self._params = params
        self._values = param_matrix(params, self.estimator.fields, 1)

    def _solve(self, actuation: Any) -> LearnedArmSolution:
        c = np.concatenate([np.asarray(actuation.tensions, dtype=float),
                            [actuation.pitch, actuation.roll, actuation.insertion]])[None]
        return self.batch.solve(c, self._params, self._values)

    def reset(self, *, actuation: Any) -> None:
        self._actuation = actuation
        self._sol = self._solve(actuation)

    def step(self, command: Any) -> None:
        self._actuation = command
        self._sol = self._solve(command)

    def equilibrium(self, actuation: Any, *, warm_start: bool = True) -> Any:
        """The shape of ``actuation`` as a :class:`~cj_envs.models.hybrid_arm.HybridArmState`
        (the estimator has no history: ``warm_start`` changes nothing)."""
        return self._state_of(self._solve(actuation), actuation)

    def _state_of(self, sol: LearnedArmSolution, actuation: Any) -> Any:
        from cj_envs.models.hybrid_arm import HybridArmState, transmitted_tension, wrist_kinematics

        frames = sol.disk_frames[0]
        rel = np.einsum("nji,njk->nik", frames[:-1, :3, :3], frames[1:, :3, :3])
        curv = _rotation_log(rel)[:, :2] / self._params.disk_spacing
        w = wrist_kinematics(frames[-1], self._params, actuation.pitch, actuation.roll, actuation.grip)
        return HybridArmState(
            curvatures=curv, disk_frames=frames.copy(), tip_frame=w["tip_frame"], jaw_points=w["jaw_points"],
            pitch_frame=w["pitch_frame"], roll_frame=w["roll_frame"], converged=True, residual=0.0, iterations=0,
            tensions=transmitted_tension(np.asarray(actuation.tensions, dtype=float), self._params),
            insertion=float(actuation.insertion), wrist=tuple(float(x) for x in actuation.wrist),
        )

    # --- named quantities ---------------------------------------------------------------
    @property
    def state(self) -> Any:
        """The current shape as a :class:`~cj_envs.models.hybrid_arm.HybridArmState` (curvatures
        from the disks' relative rotations), for drawing."""
        return self._state_of(self._sol, self._actuation)

    def actuation(self) -> Any:
        return self._actuation

    def tip_frame(self) -> np.ndarray:
        return self._sol.tip_frame[0].copy()

    def tip_position(self) -> np.ndarray:
        return self._sol.tip_frame[0, :3, 3].copy()

    def approach_direction(self) -> np.ndarray:
        return self._sol.tip_frame[0, :3, 2].copy()

    def disk_positions(self) -> np.ndarray:
        return self._sol.disk_frames[0, :, :3, 3].copy()

    def disk_frames(self) -> np.ndarray:
        return self._sol.disk_frames[0].copy()

    def jaw_points(self) -> np.ndarray:
        return self.state.jaw_points.copy()

    def backbone_points(self) -> np.ndarray:
        from cj_envs.models.hybrid_arm import backbone_points

        st = self.state
        return backbone_points(st.curvatures, self._params, insertion=st.insertion)

    def base_tensions(self) -> np.ndarray:
        from cj_envs.models.hybrid_arm import transmitted_tension

        return transmitted_tension(np.asarray(self._actuation.tensions, dtype=float), self._params)

    def converged(self) -> bool:
        return True

    def residual(self) -> float:
        return 0.0

    def out_of_range(self) -> bool:
        """Whether the current actuation or params lie outside the training ranges."""
        return bool(self._sol.out_of_range[0])


def _home(params: Any) -> Any:
    from cj_envs.backends.hybrid_arm import Actuation

    return Actuation.home(params)


# =============================================================================================
# notched tube
# =============================================================================================


@dataclasses.dataclass
class LearnedTubeState:
    """What the tube's estimator gives for a batch of n tubes (the fields the tube envs read of
    :class:`~cj_envs.models.notched_tube.NotchedTubeState`), and its recurrent state."""

    wire_pull: np.ndarray  # (n, W) N
    tip_position: np.ndarray  # (n, 3) mm
    tip_pose: np.ndarray  # (n, 4, 4)
    bending_angles: np.ndarray  # (n, 2) rad
    backbone: np.ndarray  # (n, 2 n_beams + 2, 3) mm
    segment_tension: np.ndarray  # (n, W, n_beams) N
    hidden: np.ndarray  # (n, H) the GRU's state (the friction memory)
    out_of_range: np.ndarray  # (n,) bool

    def rows(self, idx: Any) -> dict[str, np.ndarray]:
        return {f.name: getattr(self, f.name)[idx] for f in dataclasses.fields(self)}


def _tube_state(y: np.ndarray, pulls: np.ndarray, h: np.ndarray, out: np.ndarray, n_beams: int) -> LearnedTubeState:
    n, W = pulls.shape
    z = y[:, 3:6] / np.linalg.norm(y[:, 3:6], axis=-1, keepdims=True)
    x = y[:, 6:9] - np.sum(y[:, 6:9] * z, axis=-1, keepdims=True) * z
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    pose = np.zeros((n, 4, 4))
    pose[:, :3, 0], pose[:, :3, 1], pose[:, :3, 2], pose[:, :3, 3] = x, np.cross(z, x), z, y[:, 0:3]
    pose[:, 3, 3] = 1.0
    k = 11 + 3 * (2 * n_beams + 2)
    return LearnedTubeState(wire_pull=pulls.copy(), tip_position=y[:, 0:3].copy(), tip_pose=pose,
                            bending_angles=y[:, 9:11].copy(), backbone=y[:, 11:k].reshape(n, -1, 3),
                            segment_tension=y[:, k:].reshape(n, W, n_beams), hidden=h, out_of_range=out)


class LearnedNotchedTubeBatch:
    """``n`` tubes of the learned estimator, stepped together (the API of
    :class:`~cj_envs.backends.notched_tube.AnalyticNotchedTubeBatch`): one GRU step for all
    tubes per step, each with its own params (nominal or stacked) and recurrent state."""

    system = "notched_tube"
    name = "learned"

    def __init__(self, params: Any, n: int, *, checkpoint: str | os.PathLike | None = None, inference: str = "auto",
                 threads: int = 1, **analytic: Any) -> None:
        _no_analytic_kwargs(self.system, analytic, {"tip_force": None})
        if isinstance(n, bool) or int(n) != n or n < 1:
            raise ValueError(f"n must be a positive integer, got {n!r}")
        self.estimator = Estimator(checkpoint, system="notched_tube", params=params, engine=inference, threads=threads)
        self.spec = get_system("notched_tube")
        self.guard = _RangeGuard(self.estimator, "backend 'learned' of 'notched_tube'")
        self.n = int(n)
        self.n_wires = params.n_wires
        self.n_beams = params.n_beams
        self.params = params
        self.state = self._rest(params, self.n)
        self.converged = np.ones(self.n, dtype=bool)
        self.residual = np.zeros(self.n)

    @property
    def params(self) -> Any:
        """The params of the whole batch (nominal, or stacked per tube); the caller's to set."""
        return self._params

    @params.setter
    def params(self, params: Any) -> None:
        self._params = params
        self._values = param_matrix(params, self.estimator.fields, self.n)

    def _pulls(self, command: Any, rows: int) -> np.ndarray:
        pulls = np.asarray(command, dtype=float)
        if pulls.shape != (rows, self.n_wires):
            raise ValueError(f"wire pulls must have shape ({rows}, {self.n_wires}) N, got {pulls.shape}")
        return pulls

    def _advance(self, pulls: np.ndarray, values: np.ndarray, h: np.ndarray) -> LearnedTubeState:
        out = self.guard.check(pulls, values)
        y, h_new = self.estimator.step(self.spec.features(pulls, values), h)
        return _tube_state(y, pulls, h_new, out, self.n_beams)

    def _rest(self, params: Any, k: int) -> LearnedTubeState:
        """k tubes at rest: the first step of a path, with no pull."""
        values = param_matrix(params, self.estimator.fields, k)
        return self._advance(np.zeros((k, self.n_wires)), values, self.estimator.initial_state(k))

    def step(self, command: np.ndarray) -> None:
        """Apply the pulls ``command`` (n, W) N to every tube, from its current state."""
        self.state = self._advance(self._pulls(command, self.n), self._values, self.state.hidden)

    def reset(self, idx: np.ndarray, params: Any, pull_history: Sequence[np.ndarray] = ()) -> None:
        """Tubes ``idx`` at rest under ``params`` (for those tubes), then the pulls of
        ``pull_history`` (each (len(idx), W) N) applied in order. The batch's ``params`` are
        the caller's to update."""
        idx = np.asarray(idx, dtype=np.int64)
        k = idx.size
        values = param_matrix(params, self.estimator.fields, k)
        sub = self._rest(params, k)
        for pulls in pull_history:
            sub = self._advance(self._pulls(pulls, k), values, sub.hidden)
        for name, rows in sub.rows(slice(None)).items():
            getattr(self.state, name)[idx] = rows
        self.converged[idx] = True
        self.residual[idx] = 0.0

    def tip_from_rest(self, command: np.ndarray, params: Any) -> np.ndarray:
        """Tips (k, 3) mm of tubes pulled by ``command`` (k, W) N from rest (the first loading
        step of a path), under ``params`` for those k tubes; the batch's state is untouched."""
        pulls = np.asarray(command, dtype=float)
        k = pulls.shape[0]
        values = param_matrix(params, self.estimator.fields, k)
        rest = self._rest(params, k)
        return self._advance(self._pulls(pulls, k), values, rest.hidden).tip_position.copy()


class LearnedNotchedTubeBackend(OneTubeOfBatch):
    """The tube's learned estimator as a backend: :class:`LearnedNotchedTubeBatch` with one tube.

    Keyword arguments: ``checkpoint`` (None: the shipped one), ``inference`` ("auto", "torch" or "numpy"),
    ``threads`` (1); the analytic ``tip_force`` only at None (the estimator was trained without);
    the solver settings ``tol``, ``max_iter``, ``engine`` are accepted and have no effect.
    """

    system = "notched_tube"
    name = "learned"

    def __init__(self, params: Any, *, checkpoint: str | os.PathLike | None = None, inference: str = "auto",
                 threads: int = 1, **analytic: Any) -> None:
        from cj_envs.models.notched_tube import NotchedTubeParams

        if not isinstance(params, NotchedTubeParams):
            raise TypeError(f"expected NotchedTubeParams, got {type(params).__name__}")
        self._batch = LearnedNotchedTubeBatch(params, 1, checkpoint=checkpoint, inference=inference, threads=threads,
                                              **analytic)
        self.estimator = self._batch.estimator
        self._params = params

    @property
    def params(self) -> Any:
        return self._params

    def set_params(self, params: Any) -> None:
        from cj_envs.models.notched_tube import NotchedTubeParams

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

    def step(self, command: np.ndarray) -> None:
        self._batch.step(np.asarray(command, dtype=float).reshape(1, self._params.n_wires))

    @property
    def state(self) -> LearnedTubeState:
        return self._batch.state


    def converged(self) -> bool:
        return True

    def solver_residual(self) -> float:
        return 0.0

    def out_of_range(self) -> bool:
        """Whether the current pulls or params lie outside the training ranges."""
        return bool(self._batch.state.out_of_range[0])


# =============================================================================================
# helical joint and the two-joint series
# =============================================================================================


class _LearnedCableDrive:
    """Mixin for the helical batches: the estimator gives the tip position, tip axis, bending
    angle(s) and compression(s) of every env in one forward pass; the slew-rate-limited drive, the
    action modes and the remaining statics fields (``yield_ratio``, ``pulled``, the series'
    ``proximal_end``: outputs the estimator was not trained for) stay the closed-form model's.
    ``out_of_range`` (n,): whether env i's forces or params left the training ranges at its last
    solve."""

    system = ""

    def __init__(self, params: Any, num_envs: int, *, checkpoint: str | os.PathLike | None = None,
                 inference: str = "auto", threads: int = 1, **drive: Any) -> None:
        self.estimator = Estimator(checkpoint, system=self.system, params=params, engine=inference, threads=threads)
        self.spec = get_system(self.system)
        self.guard = _RangeGuard(self.estimator, f"backend 'learned' of {self.system!r}")
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        self._values = np.array(param_matrix(params, self.estimator.fields, int(num_envs)), dtype=float)
        self.out_of_range = np.zeros(int(num_envs), dtype=bool)
        self._rows_of_solve: np.ndarray | None = None
        drive["engine"] = "numpy"  # the closed-form auxiliaries only
        super().__init__(params, num_envs, **drive)  # type: ignore[call-arg]

    def set_params(self, params: Sequence[Any], idx: np.ndarray) -> None:
        params = list(params)
        idx = np.asarray(idx, dtype=np.intp)
        if len(params) == len(idx) and params:
            self._values[idx] = param_matrix(params, self.estimator.fields, len(params))
        super().set_params(params, idx)  # type: ignore[misc]

    def set_tip_load(self, load: np.ndarray, idx: np.ndarray) -> None:
        if np.any(np.asarray(load, dtype=float) != 0.0):
            raise ValueError(f"backend 'learned' of {self.system!r} was trained without a tip load; use "
                             f"backend='analytic' for tip_load")
        super().set_tip_load(load, idx)  # type: ignore[misc]

    def _solve(self, forces: np.ndarray, idx: np.ndarray | None, *, warm: bool = False, strict: bool = True) -> Any:
        self._rows_of_solve = None if idx is None else np.asarray(idx, dtype=np.intp)
        try:
            return super()._solve(forces, idx, warm=warm, strict=strict)  # type: ignore[misc]
        finally:
            self._rows_of_solve = None

    def _statics(self, forces: np.ndarray, coefficients: Any, friction: bool) -> Any:  # type: ignore[override]
        rows = self._rows_of_solve
        if rows is not None and len(rows) != len(forces):
            rows = None
        values = self._values if rows is None else self._values[rows]
        exact = type(self)._closed_form(forces, coefficients, friction)
        out = self.guard.check(forces, values)
        if rows is None and len(out) == len(self.out_of_range):
            self.out_of_range = out
        elif rows is not None:
            self.out_of_range[rows] = out
        y = self.estimator.predict(self.spec.features(forces, values))
        j = self.n_joints  # type: ignore[attr-defined]
        axis = y[:, 3:6] / np.linalg.norm(y[:, 3:6], axis=-1, keepdims=True)
        theta, comp = y[:, 6:6 + j], y[:, 6 + j:6 + 2 * j]
        if j == 1:
            theta, comp = theta[:, 0], comp[:, 0]
        return exact._replace(theta=theta, compression=comp, tip_position=y[:, 0:3].copy(), tip_axis=axis)

    @staticmethod
    def _closed_form(forces: np.ndarray, coefficients: Any, friction: bool) -> Any:
        raise NotImplementedError


class LearnedHelicalBatch(_LearnedCableDrive, AnalyticHelicalBatch):
    """``num_envs`` helical joints of the learned estimator (the API of
    :class:`~cj_envs.backends.helical.AnalyticHelicalBatch`; see :class:`_LearnedCableDrive`)."""

    system = "helical"
    _closed_form = staticmethod(AnalyticHelicalBatch._statics)


class LearnedHelicalSeriesBatch(_LearnedCableDrive, AnalyticHelicalSeriesBatch):
    """``num_envs`` two-joint series of the learned estimator (the API of
    :class:`~cj_envs.backends.helical.AnalyticHelicalSeriesBatch`; see :class:`_LearnedCableDrive`)."""

    system = "helical_series"
    _closed_form = staticmethod(AnalyticHelicalSeriesBatch._statics)


class _LearnedHelicalMixin:
    """The backend side: the batch of one is a learned batch; ``tip_frame()`` is the learned tip
    position and axis (the closed form's x axis made orthogonal to it)."""

    def __init__(self, params: Any, *, checkpoint: str | os.PathLike | None = None, inference: str = "auto",
                 threads: int = 1, control_dt: float = 0.05, force_rate: float = 200.0,
                 pull_rate: float | None = None, **analytic: Any) -> None:
        _no_analytic_kwargs(self.system, analytic, {})  # type: ignore[attr-defined]
        self._batch_class = functools.partial(self._learned_batch_class, checkpoint=checkpoint,
                                              inference=inference, threads=threads)
        super().__init__(params, control_dt=control_dt, force_rate=force_rate,  # type: ignore[call-arg]
                         pull_rate=pull_rate, engine="numpy")
        self.estimator = self.batch.estimator  # type: ignore[attr-defined]

    def tip_frame(self) -> np.ndarray:
        frame = np.array(super().tip_frame(), dtype=float)  # type: ignore[misc]
        z = self.tip_axis()  # type: ignore[attr-defined]
        x = frame[:3, 0] - np.dot(frame[:3, 0], z) * z
        x /= np.linalg.norm(x)
        frame[:3, 0], frame[:3, 1], frame[:3, 2], frame[:3, 3] = x, np.cross(z, x), z, self.tip_position()  # type: ignore[attr-defined]
        return frame

    def out_of_range(self) -> bool:
        """Whether the current forces or params lie outside the training ranges."""
        return bool(self.batch.out_of_range[0])  # type: ignore[attr-defined]


class LearnedHelicalBackend(_LearnedHelicalMixin, AnalyticHelicalBackend):
    """The helical joint's learned estimator as a backend (``HelicalReach-v0``, ``backend="learned"``).

    Keyword arguments: ``checkpoint`` (None: the shipped one), ``inference`` ("auto", "torch" or
    "numpy"), ``threads`` (1), the drive's ``control_dt`` (s), ``force_rate`` (N/s) and
    ``pull_rate`` (mm/s) as the analytic backend's; ``engine`` is accepted and has no effect. The
    estimator was trained without a tip load: a non-zero one is refused. Each solve gives the
    tip position, axis, bending angle and compression from the network, the yield ratio and the
    cable shortenings from the closed form (:class:`_LearnedCableDrive`).
    """

    name = "learned"
    _learned_batch_class = LearnedHelicalBatch


class LearnedHelicalSeriesBackend(_LearnedHelicalMixin, AnalyticHelicalSeriesBackend):
    """The two-joint series' learned estimator as a backend (``HelicalReach2-v0``,
    ``backend="learned"``); keyword arguments as :class:`LearnedHelicalBackend`'s. The
    proximal joint's end (an observation of the series), the yield ratios and the cable
    shortenings (and the displacement mode's pull → tension solve) stay the closed form's."""

    name = "learned"
    _learned_batch_class = LearnedHelicalSeriesBatch
