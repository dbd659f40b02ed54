"""Backends of the Field's-metal lattice (system ``"lattice"``).

:class:`LatticeBackend` is the protocol the lattice envs talk to; :class:`AnalyticLatticeBackend`
implements it with the quasi-static transition of :mod:`cj_envs.models.fm_lattice`
(heater zones → phase → compliant axes → successive-melting update → tendon statics).
:class:`AnalyticLatticeBatch` steps N lattices at once with the batched transition
:func:`~cj_envs.models.fm_lattice.step_batch` (the vector env's physics); the single backend is
its batch of one, so both run the same code.

Engines (``backend_kwargs={"engine": ...}`` of the lattice envs): ``"numpy"`` runs the reference
implementation (:func:`~cj_envs.models.fm_lattice.step_batch` on frozen states); ``"numba"`` one
compiled call per step over every lattice (``_fm_lattice_kernels.step_rows``: the same
transition, the state kept in arrays the kernel updates; the two agree to 1e-9,
``tests/test_lattice_numba.py``); ``"auto"`` (default) is numba when it is installed (the
``fast`` extra), else numpy. ``threads`` (numba only, default 1): a batch of at least 256
lattices per thread is split into that many chunks run on numba's threads (``prange``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Protocol

import numpy as np

from cj_envs.backends import Backend
from cj_envs.models import fm_lattice as fl
from cj_envs.models.fm_lattice import LatticeBatchState, LatticeParams, LatticeReference, LatticeState

__all__ = ["LatticeBackend", "AnalyticLatticeBackend", "AnalyticLatticeBatch"]


class LatticeBackend(Backend, Protocol):
    """Physics of the lattice, as the env sees it (mm, N, rad, s, °C)."""

    dt: float

    def reset(self, *, reference: LatticeReference | None = None) -> None:
        """All zones solid at ambient temperature, tendon unloaded, the given reference shape."""

    def step(self, command: np.ndarray) -> None:
        """Advance ``dt``: command (7,) = six heater power fractions in [0, 1] and the tendon
        displacement (mm, pulled from the flat length)."""

    def vertex_positions(self) -> np.ndarray:
        """(21, 3) lattice vertices, mm."""

    def tip_frame(self) -> np.ndarray:
        """(4, 4) g_ST: tip centre and orientation (third column: the sheet normal)."""

    def eyelet_positions(self) -> np.ndarray:
        """(7, 3) tendon eyelets and anchor, mm."""

    def temperatures(self) -> np.ndarray:
        """(6,) heater zone temperatures, °C."""

    def melted(self) -> np.ndarray:
        """(6,) bool, molten heater zones."""

    def compliant_axes(self) -> np.ndarray:
        """(3,) the compliant axis of each segment (0 solid, 1, 2, 3), locks applied."""

    def segment_bends(self) -> np.ndarray:
        """(3,) total bend of each segment from the flat sheet, rad (about ``bend_axes()``)."""

    def bend_axes(self) -> np.ndarray:
        """(3,) the axis each segment is bent about (0 for a flat segment)."""

    def reference(self) -> LatticeReference:
        """The current g_S(0) (committed bends)."""

    def tendon_tension(self) -> float:
        """N."""

    def tendon_displacement(self) -> float:
        """How far the tendon really is pulled from the flat length, mm."""

    def tendon_saturated(self) -> bool:
        """The commanded displacement needed more than the actuator's stall force."""

    def converged(self) -> bool:
        """The last step's statics converged (if not, the state was kept)."""


def _check_mode(dt: float, mode: str) -> None:
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt = {dt!r} must be > 0 (s)")
    if mode not in ("displacement", "tension"):
        raise ValueError(f"mode must be 'displacement' or 'tension', got {mode!r}")


_FIELDS = tuple(f.name for f in dataclasses.fields(LatticeParams))
_MIN_CHUNK_ROWS = 256


def _check_threads(threads, engine: str) -> int:
    if isinstance(threads, bool) or not isinstance(threads, int | np.integer) or threads < 1:
        raise ValueError(f"threads must be an integer >= 1, got {threads!r}")
    if threads > 1 and engine != "numba":
        raise ValueError(f"threads={threads} needs engine='numba' (the numpy engine runs on one thread)")
    return int(threads)


class AnalyticLatticeBatch:
    """N lattices of :mod:`cj_envs.models.fm_lattice`, one :func:`~fl.step_batch` per ``dt``.

    Each lattice has its own params row (:meth:`set_env_params`: a field that differs between
    lattices is held as an array of shape (N,), one equal everywhere stays a scalar), its own
    reference (successive melting) and its own statics; a lattice whose statics does not
    converge keeps its previous state and reports ``converged()[i] == False`` (the others go
    on). The queries return arrays with a leading N, read only (new arrays every step).
    ``engine``: see the module docstring.
    """

    system = "lattice"
    name = "analytic"

    def __init__(self, params: LatticeParams, num: int = 1, *, dt: float = 1.0, mode: str = "displacement",
                 engine: str = "auto", threads: int = 1) -> None:
        _check_mode(dt, mode)
        if not isinstance(params, LatticeParams):
            raise TypeError(f"expected LatticeParams, got {type(params).__name__}")
        if isinstance(num, bool) or int(num) != num or num < 1:
            raise ValueError(f"num must be an integer >= 1, got {num!r}")
        self.num = int(num)
        self.dt = float(dt)
        self.mode = mode
        self.engine = fl.resolve_engine(engine)
        self.threads = _check_threads(threads, self.engine)
        # chunks of rows for numba's threads; a chunk below _MIN_CHUNK_ROWS costs more to launch than it saves
        #: how many chunks of rows a threaded kernel call splits the batch into (1: serial)
        self.chunks = max(1, min(self.threads, self.num // _MIN_CHUNK_ROWS))
        self._kern = fl._numba_kernels() if self.engine == "numba" else None
        self._state = None
        self.set_params(params)
        n = self.num
        self._A = np.zeros((n, fl.N_SEGMENTS), dtype=np.int64)
        self._theta = np.zeros((n, fl.N_SEGMENTS))
        self._shape = fl._shape_core(self._A, self._theta, fl._Consts.of(self._params), eyelets=False)
        self._eyelets: np.ndarray | None = None
        self._displacement = np.zeros(n)
        self._saturated = np.zeros(n, dtype=bool)
        self._converged = np.ones(n, dtype=bool)
        self._state = fl.initial_batch_state(self._params, n)
        if self.engine == "numba":
            self._init_arrays()

    # --- params -------------------------------------------------------------------------
    @property
    def params(self) -> LatticeParams:
        """The params of all lattices: plain, or stacked (differing fields of shape (N,))."""
        return self._params

    def set_params(self, params: LatticeParams) -> None:
        """One params for every lattice."""
        if not isinstance(params, LatticeParams):
            raise TypeError(f"expected LatticeParams, got {type(params).__name__}")
        self._params = params
        self._fields = {name: getattr(params, name) for name in _FIELDS}
        self._params_changed()

    def set_env_params(self, idx: Sequence[int] | np.ndarray, params_seq: Sequence[LatticeParams]) -> None:
        """The params of lattices ``idx`` (each validated when it was made)."""
        idx = np.asarray(idx, dtype=np.int64).reshape(-1)
        if len(params_seq) != idx.size:
            raise ValueError(f"{idx.size} lattices need {idx.size} params, got {len(params_seq)}")
        changed = False
        for name in _FIELDS:
            values = [getattr(p, name) for p in params_seq]
            cur = self._fields[name]
            if isinstance(cur, np.ndarray):
                cur[idx] = values
                changed = True
            elif any(v != cur for v in values):
                arr = np.full(self.num, float(cur))
                arr[idx] = values
                self._fields[name] = arr
                changed = True
        if changed:
            stacked = object.__new__(LatticeParams)  # as models._params.stack_params builds it
            for name, value in self._fields.items():
                object.__setattr__(stacked, name, value)
            self._params = stacked
            self._params_changed()

    def _params_changed(self) -> None:
        """New params: the next step solves every lattice's statics afresh (no reuse of a
        solution whose inputs only look unchanged)."""
        if self.engine == "numba":
            self._consts = fl.kernel_constants(self._params, self.num)
            self._channel = fl._Consts.of(self._params).channel
            if getattr(self, "_command", None) is not None:
                self._command[:] = np.nan
                self._commanded = False
                self._state = None
            return
        s = self._state
        if s is not None and s.command is not None:
            self._state = dataclasses.replace(s, command=None)

    # --- physics ------------------------------------------------------------------------
    def reset(self, idx: Sequence[int] | np.ndarray | None = None, *,
              reference: LatticeReference | fl.ReferenceBatch | None = None) -> None:
        """Lattices ``idx`` (default: all) solid at their ambient temperature, tendon unloaded,
        the given reference (one for all of them, or a :class:`~fl.ReferenceBatch` of len(idx))."""
        idx = np.arange(self.num) if idx is None else np.asarray(idx, dtype=np.int64).reshape(-1)
        ra, rb = fl._ref_arrays(reference, (idx.size,))
        if self.engine == "numba":
            self._reset_arrays(idx, ra, rb)
            return
        s = self._state
        fresh = fl.initial_batch_state(self._params, self.num)
        rows = {}
        for name in ("temperature", "melted", "axes", "angles", "ref_axes", "ref_bends", "tension", "time"):
            arr = getattr(s, name).copy()
            arr[idx] = getattr(fresh, name)[idx]
            rows[name] = arr
        rows["ref_axes"][idx], rows["ref_bends"][idx] = ra, rb
        command = None
        if s.command is not None:  # NaN: those lattices' statics are solved afresh
            command = s.command.copy()
            command[idx] = np.nan
        self._state = LatticeBatchState(**rows, statics=s.statics, command=command, mode=s.mode)
        c = fl._Consts.of(self._params)
        L = fl._length(rows["ref_bends"][idx], fl._OMEGA_X[rows["ref_axes"][idx]], c.take(idx))
        self._displacement = self._displacement.copy()
        self._displacement[idx] = (fl.N_EYELETS - 1) * fl._rows(fl._flat(c.a), idx) - L
        self._saturated = self._saturated.copy()
        self._saturated[idx] = False
        self._converged = self._converged.copy()
        self._converged[idx] = True
        self._theta = self._theta.copy()
        self._theta[idx] = np.nan  # their params may have changed: recompute their shapes
        self._update_shape()

    def step(self, heaters: np.ndarray, tendon: np.ndarray) -> None:
        """Advance ``dt``: heater power fractions (N, 6) in [0, 1] and the tendon command (N,)
        (mm pulled in displacement mode, N in tension mode)."""
        if self.engine == "numba":  # the kernel checks the values before it changes anything
            u, cmd = fl._checked_step_inputs(self.num, heaters, tendon, self.dt, self.mode, values=False)
            bad = self._step_arrays(u, cmd)
            if bad:
                fl._bad_step_inputs(bad, heaters, tendon)
            return
        old = self._state
        new = fl.step_batch(old, heaters, tendon, self.dt, self._params, mode=self.mode)
        st = new.statics
        ok = st.converged
        if ok.all():
            self._state = new
            self._displacement, self._saturated = st.tendon_displacement, st.saturated
        else:  # keep the previous state of those lattices (shape, temperatures, reference); the clock runs
            keep = ~ok
            rows = {}
            for name in ("temperature", "melted", "axes", "angles", "ref_axes", "ref_bends", "tension"):
                a, b = getattr(new, name), getattr(old, name)
                rows[name] = np.where(keep.reshape(-1, *([1] * (a.ndim - 1))), b, a)
            self._state = LatticeBatchState(**rows, statics=st, time=new.time, command=new.command, mode=new.mode)
            self._displacement = np.where(keep, self._displacement, st.tendon_displacement)
            self._saturated = np.where(keep, self._saturated, st.saturated)
        self._converged = np.asarray(ok, dtype=bool)
        self._update_shape()

    def _update_shape(self) -> None:
        s = self._state
        A, theta = fl._combine(s.axes, s.angles, s.ref_axes, s.ref_bends)
        dA, dth = A != self._A, theta != self._theta
        changed = dA[:, 0] | dA[:, 1] | dA[:, 2] | dth[:, 0] | dth[:, 1] | dth[:, 2]
        if not changed.any():
            return
        c = fl._Consts.of(self._params)
        if 2 * np.count_nonzero(changed) >= changed.size:  # recomputing all beats gathering and copying
            self._shape = fl._shape_core(A, theta, c, eyelets=False)
        else:  # only the lattices that moved
            idx = np.flatnonzero(changed)
            part = fl._shape_core(A[idx], theta[idx], c.take(idx), eyelets=False)
            verts, frames = self._shape.vertices.copy(), self._shape.frames.copy()
            verts[idx], frames[idx] = part.vertices, part.frames
            self._shape = fl.LatticeShape(verts, frames, None)
        self._A, self._theta = A, theta
        self._eyelets = None

    # --- the numba engine: the state as arrays that ``step_rows`` updates ---------------------
    def __getstate__(self) -> dict:
        # the kernels module does not pickle; it is imported again (from numba's cache) on load
        return {**self.__dict__, "_kern": None}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        if self.engine == "numba":
            self._kern = fl._numba_kernels()

    def _init_arrays(self) -> None:
        s, n = self._state, self.num
        self._T, self._melted, self._axes, self._angles = s.temperature, s.melted, s.axes, s.angles
        self._ra, self._rb, self._tension, self._time = s.ref_axes, s.ref_bends, s.tension, s.time
        self._command = np.full(n, np.nan)  # NaN: solve afresh
        self._commanded = False  # a step was made since the params were set (as state.command is not None)
        self._st = (np.zeros((n, fl.N_SEGMENTS)), np.zeros(n), np.full(n, (fl.N_EYELETS - 1) * 1.0),
                    np.zeros(n, dtype=bool), np.zeros(n, dtype=bool), np.zeros(n, dtype=bool), np.zeros(n),
                    np.zeros(n), np.zeros(n, dtype=np.int64))
        self._verts = np.ascontiguousarray(self._shape.vertices)
        self._frames = np.ascontiguousarray(self._shape.frames)
        self._tables = (fl._W, fl._W2, np.ascontiguousarray(fl._U1), np.ascontiguousarray(fl._U2), fl._LEVELS,
                        np.ascontiguousarray(fl._UNIT_GRID), np.ascontiguousarray(fl._UNIT_FRAMES))
        self._state = None  # built from the arrays when asked for (:attr:`state`)
        #: the queries return new arrays after every step and reset (False: the same arrays, updated)
        self.fresh_arrays = True
        #: the statics' tol (N·mm), length_tol (mm) and max_iter, as :func:`fl._solve_rows` has them
        self._limits = (1e-9, 1e-8, 100 if self.mode == "tension" else 60)

    def _fresh_arrays(self) -> None:
        """New arrays for everything a query returns (an info of an earlier step keeps its values),
        unless the owner copies what it keeps (``fresh_arrays`` False: the single backend)."""
        self._state = None
        self._eyelets = None
        if not self.fresh_arrays:
            return
        self._T, self._melted, self._axes = self._T.copy(), self._melted.copy(), self._axes.copy()
        self._angles, self._ra, self._rb, self._tension = (self._angles.copy(), self._ra.copy(), self._rb.copy(),
                                                           self._tension.copy())
        self._displacement, self._saturated = self._displacement.copy(), self._saturated.copy()
        self._converged, self._A, self._theta = self._converged.copy(), self._A.copy(), self._theta.copy()
        self._verts, self._frames = self._verts.copy(), self._frames.copy()

    def _step_arrays(self, heaters: np.ndarray, cmd: np.ndarray) -> int:
        """One step of the kernel; its input check's code (0: stepped)."""
        self._fresh_arrays()
        k = self._kern
        step, chunks = (k.step_rows, ()) if self.chunks == 1 else (k.step_rows_threaded, (self.chunks,))
        bad = step(*chunks, np.ascontiguousarray(heaters), np.ascontiguousarray(cmd), self.dt, self.mode == "tension",
             self._channel, self._consts, *self._limits, self._T, self._melted, self._axes, self._angles, self._ra,
             self._rb, self._tension, self._command, *self._st, self._displacement, self._saturated, self._converged,
             self._A, self._theta, self._verts, self._frames, *self._tables)
        if not bad:
            self._time = self._time + self.dt
            self._commanded = True
        return bad

    def _reset_arrays(self, idx: np.ndarray, ra: np.ndarray, rb: np.ndarray) -> None:
        self._fresh_arrays()
        self._time = self._time.copy()
        K = self._consts[idx] if self._consts.shape[0] > 1 else self._consts[[0] * idx.size]
        self._T[idx] = K[:, self._kern.C_T_AMBIENT, None]
        self._melted[idx], self._axes[idx], self._angles[idx] = False, 0, 0.0
        self._ra[idx], self._rb[idx] = ra, rb
        self._tension[idx], self._time[idx] = 0.0, 0.0
        self._command[idx] = np.nan
        c = fl._Consts.of(self._params)
        L = fl._length(self._rb[idx], fl._OMEGA_X[self._ra[idx]], c.take(idx))
        self._displacement[idx] = (fl.N_EYELETS - 1) * fl._rows(fl._flat(c.a), idx) - L
        self._saturated[idx], self._converged[idx] = False, True
        self._theta[idx] = np.nan  # their params may have changed: recompute their shapes
        self._kern.update_shapes(self._consts, self._axes, self._angles, self._ra, self._rb, self._A, self._theta,
                                 self._verts, self._frames, *self._tables)
        self._shape = None

    def _array_state(self) -> LatticeBatchState:
        angles, tension, length, slack, sat, conv, res, lres, iters = (a.copy() for a in self._st)
        L_flat = (fl.N_EYELETS - 1) * fl._flat(fl._Consts.of(self._params).a)
        st = fl.TendonStatics(angles, tension, length, L_flat - length, slack, sat, conv, res, lres, iters)
        return LatticeBatchState(
            self._T.copy(), self._melted.copy(), self._axes.copy(), self._angles.copy(), self._ra.copy(),
            self._rb.copy(), self._tension.copy(), st if self._commanded else None, self._time.copy(),
            self._command.copy() if self._commanded else None, self.mode if self._commanded else None)

    # --- named quantities (N leading) -------------------------------------------------------
    @property
    def state(self) -> LatticeBatchState:
        """The raw batched model state (read only)."""
        if self._state is None:
            self._state = self._array_state()
        return self._state

    def vertex_positions(self) -> np.ndarray:
        return self._verts if self.engine == "numba" else self._shape.vertices

    def tip_frame(self) -> np.ndarray:
        return self.segment_frames()[:, fl.N_SEGMENTS]

    def segment_frames(self) -> np.ndarray:
        """(N, 4, 4, 4) g_SU, g_SV, g_SW and g_ST (the tip), mm."""
        return self._frames if self.engine == "numba" else self._shape.frames

    def eyelet_positions(self) -> np.ndarray:
        if self._eyelets is None:
            self._eyelets = fl._shape_core(self._A, self._theta, fl._Consts.of(self._params)).eyelets
        return self._eyelets

    def temperatures(self) -> np.ndarray:
        return self._T if self.engine == "numba" else self._state.temperature

    def melted(self) -> np.ndarray:
        return self._melted if self.engine == "numba" else self._state.melted

    def compliant_axes(self) -> np.ndarray:
        return self._axes if self.engine == "numba" else self._state.axes

    def bend_axes(self) -> np.ndarray:
        return self._A

    def segment_bends(self) -> np.ndarray:
        return self._theta

    def tendon_tension(self) -> np.ndarray:
        return self._tension if self.engine == "numba" else self._state.tension

    def tendon_displacement(self) -> np.ndarray:
        return self._displacement

    def tendon_saturated(self) -> np.ndarray:
        return self._saturated

    def converged(self) -> np.ndarray:
        return self._converged


class AnalyticLatticeBackend:
    """The quasi-static model of :mod:`cj_envs.models.fm_lattice`, one ``step`` per ``dt``.

    ``mode`` is the tendon control of the model (``"displacement"``, the paper's case, or
    ``"tension"``: the command's last entry is then a tension in N). A step whose statics
    does not converge keeps the previous state and reports ``converged() == False``.
    The batch of one of :class:`AnalyticLatticeBatch`; ``engine`` as there.
    """

    system = "lattice"
    name = "analytic"

    def __init__(self, params: LatticeParams, *, dt: float = 1.0, mode: str = "displacement",
                 engine: str = "auto", threads: int = 1) -> None:
        self.batch = AnalyticLatticeBatch(params, 1, dt=dt, mode=mode, engine=engine)
        self.batch.fresh_arrays = False  # the queries below copy what they return
        self.dt = self.batch.dt
        self.mode = mode
        self.engine = self.batch.engine
        #: numba threads of a native vector env made from this env (one lattice runs on one)
        self.threads = _check_threads(threads, self.engine)

    # --- Backend ------------------------------------------------------------------------
    @property
    def params(self) -> LatticeParams:
        return self.batch.params

    def set_params(self, params: LatticeParams) -> None:
        self.batch.set_params(params)

    def reset(self, *, reference: LatticeReference | None = None) -> None:
        self.batch.reset(reference=reference)

    def step(self, command: np.ndarray) -> None:
        c = np.asarray(command, dtype=float)
        if c.shape != (fl.N_HEATERS + 1,):
            raise ValueError(f"command must have shape (7,) (six heater powers and the tendon), got {c.shape}")
        self.batch.step(c[None, : fl.N_HEATERS], c[fl.N_HEATERS:])

    # --- named quantities ---------------------------------------------------------------
    @property
    def state(self) -> LatticeState:
        """The raw model state (a copy; the env never edits it)."""
        return self.batch.state.row(0)

    def vertex_positions(self) -> np.ndarray:
        return self.batch.vertex_positions()[0].copy()

    def tip_frame(self) -> np.ndarray:
        return self.batch.tip_frame()[0].copy()

    def eyelet_positions(self) -> np.ndarray:
        return self.batch.eyelet_positions()[0].copy()

    def temperatures(self) -> np.ndarray:
        return self.batch.temperatures()[0].copy()

    def melted(self) -> np.ndarray:
        return self.batch.melted()[0].copy()

    def compliant_axes(self) -> np.ndarray:
        return self.batch.compliant_axes()[0].copy()

    def bend_axes(self) -> np.ndarray:
        return self.batch.bend_axes()[0].copy()

    def segment_bends(self) -> np.ndarray:
        return self.batch.segment_bends()[0].copy()

    def reference(self) -> LatticeReference:
        s = self.batch.state
        return LatticeReference(tuple(int(a) for a in s.ref_axes[0]), tuple(float(b) for b in s.ref_bends[0]))

    def tendon_tension(self) -> float:
        return float(self.batch.tendon_tension()[0])

    def tendon_displacement(self) -> float:
        return float(self.batch.tendon_displacement()[0])

    def tendon_saturated(self) -> bool:
        return bool(self.batch.tendon_saturated()[0])

    def converged(self) -> bool:
        return bool(self.batch.converged()[0])
