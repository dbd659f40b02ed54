"""Backends of the pneumatic wrist (system ``"wrist"``).

:class:`WristBackend` is the protocol the wrist env talks to; :class:`AnalyticWristBackend`
implements it with :class:`cj_envs.models.pneumatic_wrist.WristSimulator`.

A backend is batched: the single env holds one wrist (quantities of shape ``(4,)``…), the
vector env ``n`` of them (``(n, 4)``…) with per-env params (``set_params`` of the
:func:`~cj_envs.models._params.stack_params` of their params) and resets some of them at a time
(``reset(q=..., rows=...)``). Both run the same code.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from cj_envs.backends import Backend, BackendError
from cj_envs.models._engines import check_threads
from cj_envs.models.pneumatic_wrist import WristParams, WristSimulator, WristState, param_rows, resolve_engine

__all__ = ["WristBackend", "AnalyticWristBackend"]


class WristBackend(Backend, Protocol):
    """Physics of the wrist, as the env sees it (every quantity in the model's units)."""

    control_dt: float

    def reset(self, *, q: np.ndarray, rows: np.ndarray | None = None) -> None:
        """At rest at joint position q = (δ, θ) rad, valves closed, pressures holding it; with
        ``rows``, only those wrists of a batch (q then has one row per entry of ``rows``)."""

    def step(self, command: np.ndarray, *, mode: str = "valve") -> None:
        """Advance one control step: spool commands in [-1, 1] (``"valve"``) or force references
        in N tracked by the inner PI loop (``"force"``)."""

    def wire_positions(self, out: np.ndarray | None = None) -> np.ndarray:
        """X (mm), (4,); written into ``out`` when given."""

    def wire_velocities(self, out: np.ndarray | None = None) -> np.ndarray:
        """Ẋ (mm/s), (4,); written into ``out`` when given."""

    def joint_position(self) -> np.ndarray:
        """q = (δ, θ) (rad), (2,)."""

    def bending_vector(self) -> np.ndarray:
        """θ·(cos δ, sin δ) (rad), (2,)."""

    def gauge_pressures(self, out: np.ndarray | None = None) -> np.ndarray:
        """Chamber pressures (MPa gauge), (8,): upper chambers 1–4, then lower 1–4; written into ``out`` when given."""

    def cylinder_forces(self) -> np.ndarray:
        """Pneumatic force of each cylinder, eq. (1) (N), (4,)."""

    def spool_positions(self) -> np.ndarray:
        """Valve spool positions in [-1, 1], (4,)."""


class AnalyticWristBackend:
    """The wrist model of :mod:`cj_envs.models.pneumatic_wrist`, integrated at ``sim_dt``.

    ``control_dt`` must be a whole number of internal steps. ``engine`` picks how the
    simulator's control step runs (``backend_kwargs={"engine": ...}`` of the envs): ``"numpy"``
    (the reference implementation), ``"numba"`` (the same step compiled, several times faster;
    needs ``pip install 'cj_envs[fast]'``) or ``"auto"`` (default: numba when installed, else
    numpy). The two agree to 1e-9 (``tests/test_wrist_numba.py``). ``threads`` (numba only,
    default 1) lets a vector env's batch of ≥ 256 wrists step on that many of numba's threads,
    with the same bits (:class:`~cj_envs.models.pneumatic_wrist.WristSimulator`). The state is updated in place
    (:meth:`WristSimulator.advance_in_place`): :attr:`state` is a live view, not a snapshot.
    """

    system = "wrist"
    name = "analytic"

    def __init__(self, params: WristParams, *, control_dt: float = 0.02, sim_dt: float = 1e-3,
                 engine: str = "auto", threads: int = 1) -> None:
        n = round(control_dt / sim_dt)
        if n < 1 or abs(n * sim_dt - control_dt) > 1e-9:
            raise ValueError(
                f"control_dt = {control_dt} s must be a whole multiple of the internal step sim_dt = {sim_dt} s"
            )
        self.control_dt = float(control_dt)
        self.sim_dt = float(sim_dt)
        self.n_substeps = int(n)
        try:
            self.engine = resolve_engine(engine)
            self.threads = check_threads(threads, self.engine, "backend_kwargs")
            self._sim = WristSimulator(params, dt=sim_dt, engine=self.engine, threads=self.threads)
        except ImportError as exc:
            raise BackendError(f"backend 'analytic' of 'wrist': {exc}") from exc
        self._state: WristState = self._sim.rest_state()

    # --- Backend ------------------------------------------------------------------------
    @property
    def params(self) -> WristParams:
        return self._sim.params

    def set_params(self, params: WristParams) -> None:
        if not isinstance(params, WristParams):
            raise TypeError(f"expected WristParams, got {type(params).__name__}")
        self._sim = WristSimulator(params, dt=self.sim_dt, engine=self.engine, threads=self.threads)

    def reset(self, *, q: np.ndarray, rows: np.ndarray | None = None) -> None:
        q = np.asarray(q, dtype=float)
        if rows is None:
            self._state = self._sim.rest_state(q)
            return
        rows = np.asarray(rows, dtype=np.intp)
        batch = self._state.batch_shape
        if len(batch) != 1 or q.shape != (rows.size, 2):
            raise ValueError(f"reset(rows=...) needs a state of shape (n,) and q of shape ({rows.size}, 2); "
                             f"got a state of shape {batch} and q of shape {q.shape}")
        sub = WristSimulator(param_rows(self.params, rows), dt=self.sim_dt).rest_state(q)
        # the state's arrays belong to this backend: write in place
        for name in ("b", "b_dot", "pressure", "spool", "force_integral", "force_ref_prev"):
            getattr(self._state, name)[rows] = getattr(sub, name)

    def step(self, command: np.ndarray, *, mode: str = "valve") -> None:
        self._sim.advance_in_place(self._state, command, self.n_substeps, mode=mode)

    # --- named quantities ---------------------------------------------------------------
    @property
    def state(self) -> WristState:
        """The raw simulator state (read only; the env never edits it), updated in place by
        :meth:`step`: copy its arrays to keep a snapshot."""
        return self._state

    def wire_positions(self, out: np.ndarray | None = None) -> np.ndarray:
        return self._sim.wire_positions(self._state, out=out)

    def wire_velocities(self, out: np.ndarray | None = None) -> np.ndarray:
        return self._sim.wire_velocities(self._state, out=out)

    def joint_position(self) -> np.ndarray:
        return self._sim.joint_position(self._state)

    def bending_vector(self) -> np.ndarray:
        return self._state.b.copy()

    def gauge_pressures(self, out: np.ndarray | None = None) -> np.ndarray:
        return self._sim.gauge_pressures(self._state, out=out)

    def cylinder_forces(self) -> np.ndarray:
        return self._sim.cylinder_forces(self._state)

    def spool_positions(self) -> np.ndarray:
        return self._state.spool.copy()


