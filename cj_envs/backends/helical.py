"""Backends of the helical 3D-printed joint: one joint (system ``"helical"``) and the two-joint
series of Fig. 16 (system ``"helical_series"``).

The model is quasi-static (the paper's statics, eqs. 16-20): at every control step the joint is
in equilibrium under the cable tensions of that step. What has a time scale is the cable drive:
the servo motors move the commanded quantity — cable tensions (``mode="force"``) or cable pulls
(``mode="displacement"``, the paper's eq. 1 set-up, a motor winding the cable) — towards the
command at a bounded rate (``force_rate`` N/s, ``pull_rate`` mm/s; assumptions: the paper gives
no motor speed). The protocol below is what the envs ask; they never reach into the model.

The physics lives in a *batch* (:class:`AnalyticHelicalBatch`, :class:`AnalyticHelicalSeriesBatch`):
``num_envs`` drives in arrays with a leading env axis, stepped by the model's batched statics
(:func:`~cj_envs.models.helical_joint.joint_statics`,
:func:`~cj_envs.models.helical_joint.series_statics`) with per-env params. A backend is the
batch of one (``backend.batch``) and answers the named queries from its row; the native vector
envs step ``backend.batched(num_envs)``, so a single env and a vector env run the same code.

Sign convention of both modes (as the model's): per pair of opposite cables one value, its sign
picks the cable (+x or −x, +y or −y), its magnitude is that cable's tension (N) or pull (mm); the
other cable of the pair is slack.

Two inputs beyond the paper's model: cable friction (the params' ``cable_mu``, closed form) and
an external load at the tip (:meth:`HelicalBackend.set_tip_load`, per env in the batch: force
and moment in the base frame), which the envs with a load solve by the model's loaded chain
(:func:`~cj_envs.models.helical_joint.loaded_statics`, warm-started from their last tip) — in
force mode only. ``joint_frames`` and ``bending_planes`` (rendering) are the unloaded arcs.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any, ClassVar, Protocol

import numpy as np

from cj_envs.backends import Backend, BackendError
from cj_envs.models import helical_joint as hj
from cj_envs.models._engines import resolve_engine
from cj_envs.models._params import stack_params
from cj_envs.models.helical_joint import (
    HelicalJointParams,
    HelicalSeriesParams,
    JointCoefficients,
    SeriesCoefficients,
)

__all__ = [
    "HelicalBackend",
    "AnalyticHelicalBackend",
    "AnalyticHelicalSeriesBackend",
    "AnalyticHelicalBatch",
    "AnalyticHelicalSeriesBatch",
]

_MODES = ("force", "displacement")
_ROW0 = np.array([0])


class HelicalBackend(Backend, Protocol):
    """Physics of a cable-driven helical joint (or series), in the model's units."""

    control_dt: float
    n_cables: int  # 2 for one joint, 4 for the series (one value per cable pair)
    #: the state as arrays with a leading env axis of length 1 (see :class:`AnalyticHelicalBatch`)
    batch: Any

    def batched(self, num_envs: int) -> Any:
        """``num_envs`` copies of this physics (params, drive rates) in one batch, for vector envs."""

    def reset(self, *, forces: np.ndarray | None = None, pulls: np.ndarray | None = None) -> None:
        """At equilibrium under ``forces`` (N) or, for a displacement-driven joint, ``pulls`` (mm)."""

    def step(self, command: np.ndarray, *, mode: str = "force") -> None:
        """One control step: tensions (N) or pulls (mm) move towards ``command`` at the drive's rate."""

    def cable_forces(self) -> np.ndarray:
        """Signed tensions of the pulled cables (N), (n_cables,)."""

    def cable_pulls(self) -> np.ndarray:
        """Signed path shortening of the pulled cable of each pair (mm), (n_cables,)."""

    def tip_position(self) -> np.ndarray:
        """Tip position in the base frame (mm), (3,)."""

    def tip_axis(self) -> np.ndarray:
        """Tip axis (the tip frame's z) in the base frame, (3,)."""

    def tip_frame(self) -> np.ndarray:
        """Tip frame in the base frame (4, 4), position in mm."""

    def joint_frames(self) -> np.ndarray:
        """End frame of each joint (n_joints, 4, 4); the last is the tip."""

    def bending_angles(self) -> np.ndarray:
        """θ of each joint (rad), (n_joints,)."""

    def bending_planes(self) -> np.ndarray:
        """β of each joint in its own frame (rad), (n_joints,)."""

    def yield_ratios(self) -> np.ndarray:
        """Peak stress / yield strength of each joint, (n_joints,); > 1 is plastic."""

    def solver_failed(self) -> bool:
        """True when the last step's pull → tension solve (or loaded solve) failed (the state was kept)."""

    def set_tip_load(self, load: np.ndarray) -> None:
        """External tip load (6,): force (N) and moment (N·mm) in the base frame; force mode only."""


def _check_rate(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a number, got {value!r} of type {type(value).__name__}")
    value = float(value)
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return value


def _full_rows(coefficients: Any, n: int) -> Any:
    """The coefficients with every field a writable (n,) array (nested coefficients too)."""
    def full(v: Any) -> Any:
        return _full_rows(v, n) if dataclasses.is_dataclass(v) else np.broadcast_to(np.asarray(v, float), (n,)).copy()

    return type(coefficients)(**{f.name: full(getattr(coefficients, f.name)) for f in dataclasses.fields(coefficients)})


# The row helpers below run at every reset of a vector env: they walk the instance's fields
# directly (full-row coefficients hold only arrays and nested coefficients).


def _write_rows(dst: Any, idx: np.ndarray, src: Any) -> None:
    for name, target in vars(dst).items():
        value = getattr(src, name)
        if type(target) is np.ndarray:
            target[idx] = value
        else:
            _write_rows(target, idx, value)


def _take_rows(coefficients: Any, idx: np.ndarray) -> Any:
    return type(coefficients)(**{name: v[idx] if type(v) is np.ndarray else _take_rows(v, idx)
                                 for name, v in vars(coefficients).items()})


class _CableDriveBatch:
    """``num_envs`` slew-rate-limited cable drives and the equilibria they hold.

    State (arrays with a leading env axis, replaced at every step and written row-wise at resets):
    ``forces`` (n, n_cables) N and ``pulls`` (n, n_cables) mm of the pulled cables, ``failed``
    (n,) (the last pull → tension solve failed and the state was kept), and from the model's
    statics ``tip_position`` (n, 3) mm, ``tip_axis`` (n, 3), ``theta`` (n, n_joints) rad,
    ``yield_ratio`` (n, n_joints) and ``proximal_end`` (n, 3) mm (the series' first joint; the
    tip for one joint). ``coefficients`` hold each env's params (see :meth:`set_params`).
    """

    n_cables: ClassVar[int] = 0
    n_joints: ClassVar[int] = 0
    _params_class: ClassVar[type] = object
    _coefficients_class: ClassVar[type] = object

    def __init__(self, params: Any, num_envs: int, *, control_dt: float, force_rate: float,
                 pull_rate: float, engine: str = "numpy") -> None:
        #: "numpy" or "numba": how the statics run (numba where the batch has ``_statics_numba``;
        #: the MuJoCo batches run their own)
        self.engine = resolve_engine(engine)
        if self.engine == "numba" and hasattr(self, "_statics_numba"):
            self._statics = self._statics_numba  # picked once; the class's _statics stays numpy
        if not isinstance(params, self._params_class):
            raise TypeError(f"expected {self._params_class.__name__}, got {type(params).__name__}")
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        self.num_envs = int(num_envs)
        self.control_dt = _check_rate("control_dt", control_dt)
        self.force_rate = _check_rate("force_rate", force_rate)
        self.pull_rate = _check_rate("pull_rate", pull_rate)
        self.coefficients = _full_rows(self._coefficients_class.of(params), self.num_envs)
        n, k = self.num_envs, self.n_cables
        self._force_step = self.force_rate * self.control_dt  # N per step
        self._pull_step = self.pull_rate * self.control_dt  # mm per step
        self._never_failed = np.zeros(n, dtype=bool)
        self._never_failed.flags.writeable = False
        self.forces = np.zeros((n, k))
        self.failed = self._never_failed
        #: (n, 6) external load at each tip, base frame: F_x, F_y, F_z (N), M_x, M_y, M_z (N·mm)
        self.tip_load = np.zeros((n, 6))
        self._loaded = np.zeros(n, dtype=bool)  # rows with a non-zero tip load (the loaded chain)
        self._any_loaded = False
        self._friction = self.coefficients_have_friction()
        self._set_statics(self._statics(self.forces, self.coefficients, self._friction))
        self.pulls = self._pulled

    # --- params and state -------------------------------------------------------------------
    def set_params(self, params: Sequence[Any], idx: np.ndarray) -> None:
        """Give env ``idx[j]`` the params ``params[j]``: its tensions and pulls are kept, the
        joint's equilibrium under them is re-evaluated."""
        params = list(params)
        idx = np.asarray(idx, dtype=np.intp)
        if len(params) != len(idx):
            raise ValueError(f"set_params: {len(params)} params for {len(idx)} envs")
        for p in params:
            if not isinstance(p, self._params_class):
                raise TypeError(f"expected {self._params_class.__name__}, got {type(p).__name__}")
        _write_rows(self.coefficients, idx, self._coefficients_class.of(stack_params(params)))
        self._friction = self.coefficients_have_friction()
        self._write_statics(idx, self._solve(self.forces[idx], idx))

    def coefficients_of(self, idx: np.ndarray) -> Any:
        """The model coefficients of envs ``idx`` (every field a (len(idx),) array)."""
        return _take_rows(self.coefficients, np.asarray(idx, dtype=np.intp))

    def set_tip_load(self, load: np.ndarray, idx: np.ndarray) -> None:
        """Give envs ``idx`` the tip loads ``load`` (len(idx), 6) (N, N·mm, base frame); their
        equilibrium under the kept tensions is re-evaluated. Force mode only (see :meth:`step`)."""
        idx = np.asarray(idx, dtype=np.intp)
        load = np.asarray(load, dtype=float)
        if load.shape != (len(idx), 6) or not np.all(np.isfinite(load)):
            raise ValueError(f"tip_load must be {len(idx)} rows of 6 finite values (N, N·mm), got shape {load.shape}")
        self.tip_load[idx] = load
        self._loaded[idx] = np.any(load != 0.0, axis=1)
        self._any_loaded = bool(self._loaded.any())
        self._write_statics(idx, self._solve(self.forces[idx], idx))

    def coefficients_have_friction(self) -> bool:
        """True when any env has cable friction (its statics take the friction path)."""
        c = self.coefficients
        joints = (c.proximal, c.distal) if hasattr(c, "proximal") else (c,)
        return any(bool(np.any(j.cable_mu)) for j in joints)

    def reset(self, idx: np.ndarray, *, forces: np.ndarray | None = None, pulls: np.ndarray | None = None) -> None:
        """Put envs ``idx`` at equilibrium under ``forces`` (len(idx), n_cables) N or ``pulls`` mm."""
        if (forces is None) == (pulls is None):
            raise ValueError("reset needs exactly one of forces= (N) or pulls= (mm)")
        idx = np.asarray(idx, dtype=np.intp)
        if forces is not None:
            forces = self._rows("forces", forces, len(idx))
            statics = self._solve(forces, idx)
            pulls = statics.pulled
        else:
            self._check_unloaded(idx)
            pulls = self._rows("pulls", pulls, len(idx))
            forces, ok = self._forces_of(pulls, _take_rows(self.coefficients, idx), None)
            if not np.all(ok):
                bad = idx[~ok].tolist()
                raise RuntimeError(f"no equilibrium found for the initial pulls of envs {bad}: {pulls[~ok]} mm")
            statics = self._solve(forces, idx)
        self._write_statics(idx, statics)
        self.forces[idx], self.pulls[idx] = forces, pulls
        if self.failed[idx].any():
            self.failed = self.failed.copy()
            self.failed[idx] = False

    def step(self, command: np.ndarray, *, mode: str = "force") -> None:
        """One control step of every env: ``command`` (num_envs, n_cables), tensions (N) or pulls (mm)."""
        if mode == "force":
            limit = self._force_step
            forces = self.forces + np.minimum(np.maximum(command - self.forces, -limit), limit)
            self._unconverged = None
            statics = self._solve(forces, None, warm=True, strict=False)
            if self._unconverged is None:
                self.forces, self.failed = forces, self._never_failed
                self._set_statics(statics)
            else:  # a loaded solve that failed keeps that env's previous equilibrium (and says so)
                self.failed = np.zeros(self.num_envs, dtype=bool)
                self.failed[self._unconverged] = True
                keep = self.failed[:, None]
                self.forces = np.where(keep, self.forces, forces)
                self._set_statics(type(statics)(*(np.where(keep if old.ndim == 2 else self.failed, old, new)
                                                  for old, new in zip(self.statics, statics, strict=True))))
            self.pulls = self._pulled
        elif mode == "displacement":
            self._check_unloaded(None)
            limit = self._pull_step
            pulls = self.pulls + np.minimum(np.maximum(command - self.pulls, -limit), limit)
            forces, ok = self._forces_of(pulls, self.coefficients, self.forces != 0.0)
            self.failed = ~ok
            keep = self.failed[:, None]  # a failed solve keeps the previous equilibrium (and says so)
            self.pulls = np.where(keep, self.pulls, pulls)
            self.forces = np.where(keep, self.forces, forces)
            self._set_statics(self._statics(self.forces, self.coefficients, self._friction))
        else:
            raise ValueError(f"mode must be one of {_MODES}, got {mode!r}")

    def pose_of_forces(self, forces: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tip position (len(idx), 3) mm and axis of envs ``idx`` under ``forces`` (their params)."""
        idx = np.asarray(idx, dtype=np.intp)
        statics = self._solve(self._rows("forces", forces, len(idx)), idx)
        return statics.tip_position, statics.tip_axis

    # --- helpers ----------------------------------------------------------------------------
    def _solve(self, forces: np.ndarray, idx: np.ndarray | None, *, warm: bool = False, strict: bool = True) -> Any:
        """The statics of envs ``idx`` (None: all) under ``forces``: closed form, and the loaded
        chain (:func:`~cj_envs.models.helical_joint.loaded_statics`) for the envs with a tip load,
        warm-started from their current tips (``warm``: the steps) or from the unloaded ones (resets:
        then a vector env's row and a single env give the same bits whatever came before). A loaded
        solve that does not converge raises (``strict``) or is listed in ``_unconverged``."""
        if idx is not None and self.num_envs == 1 and len(idx) == 1:  # a single env's row 0: its whole batch
            idx = None
        all_rows = idx is None
        coefficients = self.coefficients if all_rows else _take_rows(self.coefficients, idx)
        statics = self._statics(forces, coefficients, self._friction)
        if not self._any_loaded:
            return statics
        loaded = self._loaded if all_rows else self._loaded[idx]
        if not loaded.any():
            return statics
        rows = np.flatnonzero(loaded)
        env_rows = rows if all_rows else idx[rows]
        guess = self.statics.tip_position[env_rows] if warm else None
        solved = hj.loaded_statics(forces[rows], _take_rows(coefficients, rows), self.tip_load[env_rows],
                                   guess=guess)
        statics = type(statics)(*(np.array(v, copy=True) for v in statics))
        for name in statics._fields:
            value = getattr(solved, name)
            target = getattr(statics, name)
            target[rows] = value[:, 0] if target.ndim == 1 else value
        if not np.all(solved.converged):
            bad = env_rows[~solved.converged]
            if strict:
                raise RuntimeError(f"the loaded statics of envs {bad.tolist()} did not converge (tip load too large?)")
            self._unconverged = bad
        return statics

    def _check_unloaded(self, idx: np.ndarray | None) -> None:
        if self._any_loaded and (self._loaded if idx is None else self._loaded[idx]).any():
            raise ValueError("a tip load is supported in force mode only (the pull → tension solve of the "
                             "displacement mode is the unloaded model's)")

    def _rows(self, name: str, value: Any, n: int) -> np.ndarray:
        v = np.asarray(value, dtype=float)
        if v.shape != (n, self.n_cables) or not np.isfinite(v).all():
            raise ValueError(f"{name} must be {n} rows of {self.n_cables} finite values, got shape {v.shape}")
        return v

    def _write_statics(self, idx: np.ndarray, statics: Any) -> None:
        for field, value in zip(self.statics, statics, strict=True):
            field[idx] = value

    def _set_statics(self, statics: Any) -> None:
        self.statics = statics
        self._pulled = statics.pulled

    @property
    def tip_position(self) -> np.ndarray:
        return self.statics.tip_position

    @property
    def tip_axis(self) -> np.ndarray:
        return self.statics.tip_axis

    # subclasses: _statics, _forces_of, theta, yield_ratio, proximal_end


class AnalyticHelicalBatch(_CableDriveBatch):
    """``num_envs`` single helical joints (closed form: the pull → tension solve never fails)."""

    n_cables = 2
    n_joints = 1
    _params_class = HelicalJointParams
    _coefficients_class = JointCoefficients

    @staticmethod
    def _statics(forces: np.ndarray, coefficients: JointCoefficients, friction: bool) -> hj.JointStatics:
        return hj.joint_statics(forces, coefficients, friction=friction)

    def _statics_numba(self, forces: np.ndarray, coefficients: JointCoefficients, friction: bool) -> hj.JointStatics:
        """:meth:`_statics` on the numba engine (the frictionless path compiled, the rest numpy)."""
        return hj.joint_statics(forces, coefficients, friction=friction, engine="numba")

    @property
    def theta(self) -> np.ndarray:
        return self.statics.theta[:, None]

    @property
    def yield_ratio(self) -> np.ndarray:
        return self.statics.yield_ratio[:, None]

    @property
    def proximal_end(self) -> np.ndarray:
        return self.statics.tip_position

    @staticmethod
    def _forces_of(pulls: np.ndarray, coefficients: JointCoefficients, taut: Any) -> tuple[np.ndarray, np.ndarray]:
        fx, fy = hj.forces_from_cable_pulls(pulls[:, 0], pulls[:, 1], coefficients)
        return np.stack([fx, fy], axis=-1), np.ones(len(pulls), dtype=bool)


class AnalyticHelicalSeriesBatch(_CableDriveBatch):
    """``num_envs`` two-joint series of Fig. 16; pulls → tensions by the model's exact LCP solve,
    warm-started per env from the taut cables of its previous step."""

    n_cables = 4
    n_joints = 2
    _params_class = HelicalSeriesParams
    _coefficients_class = SeriesCoefficients

    @staticmethod
    def _statics(forces: np.ndarray, coefficients: SeriesCoefficients, friction: bool) -> hj.SeriesStatics:
        return hj.series_statics(forces, coefficients, friction=friction)

    def _statics_numba(self, forces: np.ndarray, coefficients: SeriesCoefficients, friction: bool) -> hj.SeriesStatics:
        """:meth:`_statics` on the numba engine (the frictionless path compiled, the rest numpy)."""
        return hj.series_statics(forces, coefficients, friction=friction, engine="numba")

    @property
    def theta(self) -> np.ndarray:
        return self.statics.theta

    @property
    def yield_ratio(self) -> np.ndarray:
        return self.statics.yield_ratio

    @property
    def proximal_end(self) -> np.ndarray:
        return self.statics.proximal_end

    @staticmethod
    def _forces_of(pulls: np.ndarray, coefficients: SeriesCoefficients, taut: Any) -> tuple[np.ndarray, np.ndarray]:
        return hj.series_forces_from_cable_pulls(pulls, coefficients, taut=taut)


class _SlewedCableDrive:
    """A backend: the batch of one, answering the protocol's named queries from its row."""

    system = ""
    name = "analytic"
    n_cables = 0
    _params_class: type = object
    _batch_class: type[_CableDriveBatch] = _CableDriveBatch

    def __init__(self, params, *, control_dt: float, force_rate: float, pull_rate: float | None,
                 engine: str = "numpy") -> None:
        self._check_params(params)
        self._params = params
        force_rate = _check_rate("force_rate", force_rate)
        # default pull rate: the pull one cable needs per newton on the nominal joint, times force_rate
        pull_rate = _check_rate("pull_rate", pull_rate) if pull_rate is not None else (
            force_rate * self._pull_per_newton(params)
        )
        try:  # the first statics load (or compile) the numba kernel
            self.batch = self._batch_class(params, 1, control_dt=control_dt, force_rate=force_rate,
                                           pull_rate=pull_rate, engine=engine)
        except ImportError as exc:
            raise BackendError(f"backend 'analytic' of '{self.system}': {exc}") from exc
        #: "numpy" or "numba" (what ``engine`` resolved to)
        self.engine = self.batch.engine

    # --- Backend ------------------------------------------------------------------------
    @property
    def params(self):
        return self._params

    @property
    def control_dt(self) -> float:
        return self.batch.control_dt

    @property
    def force_rate(self) -> float:
        return self.batch.force_rate

    @property
    def pull_rate(self) -> float:
        return self.batch.pull_rate

    def batched(self, num_envs: int) -> _CableDriveBatch:
        return self._batch_class(self._params, num_envs, control_dt=self.control_dt, force_rate=self.force_rate,
                                 pull_rate=self.pull_rate, engine=self.engine)

    def _check_params(self, params) -> None:
        if not isinstance(params, self._params_class):
            raise TypeError(f"expected {self._params_class.__name__}, got {type(params).__name__}")

    def set_params(self, params) -> None:
        self._check_params(params)
        self._params = params
        self.batch.set_params([params], _ROW0)

    def set_tip_load(self, load: np.ndarray | Sequence[float]) -> None:
        """External load at the tip, base frame: (F_x, F_y, F_z) N and (M_x, M_y, M_z) N·mm (zeros:
        none). The joint is re-balanced under its tensions; force mode only."""
        v = np.asarray(load, dtype=float).reshape(-1)
        if v.shape != (6,) or not np.isfinite(v).all():
            raise ValueError(f"tip_load must be 6 finite values (N, N·mm), got {load!r}")
        self.batch.set_tip_load(v[None], _ROW0)

    def tip_load(self) -> np.ndarray:
        """The tip load (6,) (N, N·mm, base frame)."""
        return self.batch.tip_load[0].copy()

    def reset(self, *, forces: np.ndarray | None = None, pulls: np.ndarray | None = None) -> None:
        if (forces is None) == (pulls is None):
            raise ValueError("reset needs exactly one of forces= (N) or pulls= (mm)")
        if forces is not None:
            self.batch.reset(_ROW0, forces=self._vector("forces", forces)[None])
        else:
            self.batch.reset(_ROW0, pulls=self._vector("pulls", pulls)[None])

    def step(self, command: np.ndarray, *, mode: str = "force") -> None:
        if mode not in _MODES:
            raise ValueError(f"mode must be one of {_MODES}, got {mode!r}")
        self.batch.step(self._vector("command", command)[None], mode=mode)

    # --- named quantities ---------------------------------------------------------------
    def cable_forces(self) -> np.ndarray:
        return self.batch.forces[0].copy()

    def cable_pulls(self) -> np.ndarray:
        return self.batch.pulls[0].copy()

    def tip_position(self) -> np.ndarray:
        return self.batch.tip_position[0].copy()

    def tip_axis(self) -> np.ndarray:
        return self.batch.tip_axis[0].copy()

    def tip_frame(self) -> np.ndarray:
        return self.joint_frames()[-1]

    def bending_angles(self) -> np.ndarray:
        return self.batch.theta[0].copy()

    def yield_ratios(self) -> np.ndarray:
        return self.batch.yield_ratio[0].copy()

    def solver_failed(self) -> bool:
        return bool(self.batch.failed[0])

    # --- helpers --------------------------------------------------------------------------
    def _vector(self, name: str, value: np.ndarray) -> np.ndarray:
        v = np.asarray(value, dtype=float).reshape(-1)
        if v.shape != (self.n_cables,) or not np.isfinite(v).all():
            raise ValueError(f"{name} must be {self.n_cables} finite values, got {value!r}")
        return v

    # subclasses: _pull_per_newton, joint_frames, bending_planes


class AnalyticHelicalBackend(_SlewedCableDrive):
    """One helical joint, :mod:`cj_envs.models.helical_joint` (closed form: never fails).

    ``engine`` (``backend_kwargs={"engine": ...}``): ``"numpy"`` (the reference), ``"numba"``
    (the frictionless statics as one compiled call per step, :mod:`cj_envs.models._helical_kernels`;
    needs ``pip install 'cj_envs[fast]'``; agrees to 1e-12) or ``"auto"`` (default: numba when
    installed). Cable friction and tip loads take the numpy code on either engine.
    """

    system = "helical"
    n_cables = 2
    _params_class = HelicalJointParams
    _batch_class = AnalyticHelicalBatch

    def __init__(self, params: HelicalJointParams, *, control_dt: float = 0.05, force_rate: float = 200.0,
                 pull_rate: float | None = None, engine: str = "auto") -> None:
        super().__init__(params, control_dt=control_dt, force_rate=force_rate, pull_rate=pull_rate, engine=engine)

    @staticmethod
    def _pull_per_newton(p: HelicalJointParams) -> float:
        return p.axial_compliance + 0.5 * p.D * p.bending_compliance

    def _configuration(self) -> hj.JointConfiguration:
        f = self.batch.forces[0]
        return hj.joint_configuration(f[0], f[1], self._params)

    def joint_frames(self) -> np.ndarray:
        return self._configuration().tip[None]

    def bending_planes(self) -> np.ndarray:
        return np.array([float(self._configuration().beta)])


class AnalyticHelicalSeriesBackend(_SlewedCableDrive):
    """The two-joint series of Fig. 16; pulls → tensions by the model's exact LCP solve.
    ``engine``: as for :class:`AnalyticHelicalBackend` (the frictionless series statics compiled;
    the LCP solve of the displacement mode stays numpy)."""

    system = "helical_series"
    n_cables = 4
    _params_class = HelicalSeriesParams
    _batch_class = AnalyticHelicalSeriesBatch

    def __init__(self, params: HelicalSeriesParams, *, control_dt: float = 0.05, force_rate: float = 200.0,
                 pull_rate: float | None = None, engine: str = "auto") -> None:
        super().__init__(params, control_dt=control_dt, force_rate=force_rate, pull_rate=pull_rate, engine=engine)

    @staticmethod
    def _pull_per_newton(p: HelicalSeriesParams) -> float:
        # a distal cable pulled alone: it shortens over both joints
        return float(hj.series_cable_displacements(np.array([0.0, 0.0, 1.0, 0.0]), p)[4])

    def _configuration(self) -> hj.SeriesConfiguration:
        return hj.series_configuration(self.batch.forces[0], self._params)

    def joint_frames(self) -> np.ndarray:
        cfg = self._configuration()
        return np.stack([cfg.proximal_tip, cfg.tip])

    def bending_planes(self) -> np.ndarray:
        return self._configuration().beta.copy()
