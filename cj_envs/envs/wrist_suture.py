"""``cj_envs/WristSuture-v0``: the suturing rotation of the pneumatic forceps wrist.

## Description

The pneumatically driven forceps wrist of Haraguchi et al. (MODELS.md §W): a machined spring
joint (L = 20 mm) bent in two DOF by four push-pull NiTi wires, each moved by a pneumatic
cylinder through a 5-port servo valve. The gripper at the tip holds a suturing needle. The task
is the paper's suturing motion, eq. (7): sweep the bending direction
``delta_ref = 90° sin(0.6 pi t)`` while holding the bending angle ``theta_ref = 60°``, which
turns the needle about the shaft axis. Options give the paper's 1-DOF test of eq. (6)
(``theta_ref = 60° sin(0.6 pi t)`` at ``delta = 0``) and randomized references for training.

The physics (cylinders, valves with lag, chamber pressures, the friction of eq. 4 in a
stick-slip form, the strain energy of eq. 5) runs at 1 kHz under a 50 Hz control step; see
:mod:`cj_envs.models.pneumatic_wrist`.

## Action Space

``Box(-1, 1, (4,), float32)``, one entry per cylinder i = 1..4. With
``action_mode="valve"`` (default) it is the spool command of the cylinder's servo valve
(+1: upper chamber fully open to supply, lower to exhaust; -1 the reverse). With
``action_mode="force"`` it is a force reference ``a_i · max_force`` (N, max_force =
A_u · P_supply ≈ 30.2 N) tracked by the paper's inner PI force loop with derivative
feed-forward, simulated at 1 kHz.

| Num | Action                                  | Min | Max | Unit                       |
|-----|-----------------------------------------|-----|-----|----------------------------|
| 0-3 | valve spool command / force reference   | -1  | 1   | – / fraction of max_force  |

Values outside [-1, 1] are clipped into it (the native vector env clips alike); the clipped action
is what the valves or the force loop receive, the observation's previous action shows and the
ctrl and rate terms weigh. An action of another shape, or one that is not finite, raises
``ValueError``.

## Observation Space

``Box(low, high, (20 + 4·(n_preview + 1),), float32)``; default n_preview = 3 → 36 entries.
Bounds: X and X_ref within ±stroke (10 mm), Ẋ within ±500 mm/s, pressures within
[-0.101, 7.0] MPa gauge, previous action within ±1.

| Num     | Observation                                           | Unit       |
|---------|-------------------------------------------------------|------------|
| 0-3     | cylinder rod (wire) displacements X_1..X_4            | mm         |
| 4-7     | rod velocities Ẋ_1..Ẋ_4                              | mm/s       |
| 8-11    | upper-chamber pressures P_1u..P_4u                    | MPa gauge  |
| 12-15   | lower-chamber pressures P_1l..P_4l                    | MPa gauge  |
| 16-19   | previous action                                       | –          |
| 20-...  | reference X_ref(t_k + j·dt), j = 0..n_preview, 4 each | mm         |

X_ref = X(q_ref) by eq. (2); the sample j = 1 is where the current action is judged.

## Rewards

``reward = reward_tracking + reward_ctrl + reward_rate`` with

* ``reward_tracking = -tracking_weight · e``, e = |b − b_ref| in degrees, the distance between
  the bending vectors b = θ·(cos δ, sin δ) of joint and reference after the step (well defined
  at θ = 0, unlike δ);
* ``reward_ctrl = -ctrl_weight · mean(a²)`` (valve effort);
* ``reward_rate = -rate_weight · mean((a − a_prev)²)`` (chatter).

Every term is in ``info``, with ``tracking_error_deg``, ``delta_error_deg`` (wrapped; 0 where
``delta_defined`` is False, i.e. |θ_ref| < 5°), ``theta_error_deg`` (signed, along the
reference direction), ``q_deg``, ``q_ref_deg`` and ``obs_clipped``: some observation entry lay
outside the bounds above and was clipped into them — a rod faster than ±500 mm/s (a few steps
in 10⁵ under ``wide`` randomization, more under extreme params), a pressure past the cap, or a
reference beyond the stroke — which the observation alone would hide.

## Starting State

At rest at the reference's initial pose plus a uniform offset of ±``init_noise_deg`` on each
axis of the bending vector, valves closed, chamber pressures holding the joint.

## Episode End

No termination; truncation after 500 steps (10 s, three periods of eq. 7) through
``max_episode_steps``.

## Arguments

* ``action_mode``: ``"valve"`` (default) or ``"force"``.
* ``reference``: ``"suture"`` (eq. 7, default), ``"bend"`` (eq. 6), ``"random"`` (a suture- or
  bend-type reference with random amplitude, level, frequency and phase each episode), or a
  dict ``{"kind": "suture"|"bend", "amplitude_deg", "level_deg", "frequency_hz", "phase_rad",
  "direction_deg"}``. ``reset(options={"reference": ...})`` overrides it for one episode.
* ``n_preview`` (3), ``control_frequency`` (50 Hz), ``sim_frequency`` (1000 Hz).
* ``tracking_weight`` (0.1 per degree), ``ctrl_weight`` (0.005), ``rate_weight`` (0.01),
  ``init_noise_deg`` (2.0).
* ``params``, ``backend`` ("analytic"), ``randomization`` (preset name or spec), ``render_mode``
  ("rgb_array": 720×480 frames, ~8 ms each: the wrist, its reference pose, gripper, needle and
  tip trail in 3D, and δ, θ against δ_ref, θ_ref over the episode, with legends and a caption).
* Every numeric kwarg is checked when the env is made: a value of another type (a string, None,
  a bool; a float for ``n_preview``) raises ``TypeError`` and one out of its range (or NaN, ±inf)
  ``ValueError``, each naming the kwarg; ``sim_frequency`` must be a whole multiple of
  ``control_frequency`` and at least 500 Hz (the simulator steps at most 2 ms). The numbers of a
  reference dict are checked alike (``reference frequency_hz``, …).
* ``backend_kwargs``: ``{"engine": "auto" | "numpy" | "numba"}`` picks how the simulator runs
  its control step (default ``"auto"``: the compiled numba kernel when numba is installed,
  ``pip install 'cj_envs[fast]'``, else the numpy reference; the two agree to 1e-9);
  ``"threads": k`` (numba only, default 1): the native vector env's batch (≥ 256 envs) steps
  on k of numba's threads, with the same trajectories; it pays on idle cores only.
* ``backend="mujoco"`` (the ``mujoco`` extra): the spring as ball-jointed links, the wires as
  spatial tendons with eq. (4)'s friction, the valves and chambers of the analytic model driving
  them in real time (dynamic; :mod:`cj_envs.backends.mujoco_wrist`; ``backend_kwargs``:
  ``n_links`` (6: at rest under K(q) the tip within 0.19 % / 0.61 % of L of the pose, median /
  p95), ``rod_dynamics`` (``"joints"``, or ``"tendons"``: where the cylinders' mass and viscous
  term act), ``gravity`` (False), ``spring_mass`` (kg), ``jaw_length`` (mm), ``mj_timestep`` (s,
  MuJoCo's step: a whole multiple of ``1/sim_frequency`` dividing ``1/control_frequency``, at
  most 10 ms; default 5 ms with ``"joints"``, the pneumatics' step with ``"tendons"``; the
  pneumatics stay at ``1/sim_frequency``, 1 ms), ``engine``
  (``"auto"`` or ``"numpy"``, the pneumatics between MuJoCo steps)); accuracy, speed (~0.29×
  Reacher-v5's steps/s at the defaults) and how to choose: docs/MUJOCO.md. The same spaces;
  ``render_mode="rgb_array"`` then gives MuJoCo's 640×480 frame
  with the reference tip as an orange marker, ``render_mode="human"`` MuJoCo's viewer where a
  display exists.

## Version History

* v0: initial version. Later, with the same dynamics: ``info["obs_clipped"]``; an action of
  another shape is refused (it was reshaped when its size fitted); kwargs of a wrong type or
  value (a float ``n_preview``, a ``sim_frequency`` that is not a whole multiple of
  ``control_frequency``) are refused by name when the env is made; frames drawn once and updated.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

from cj_envs.envs.base import CJEnv
from cj_envs.envs.base import checked_number as _checked_number
from cj_envs.envs.vector import CJVectorEnv
from cj_envs.evaluation import EvalProtocol
from cj_envs.models._params import update_stacked
from cj_envs.models.pneumatic_wrist import (
    P_ATM,
    WristParams,
    bending_vector,
    joint_from_bending_vector,
    pair,
)

__all__ = ["WristSutureEnv", "WristSutureVectorEnv", "Reference"]

_DEG = math.pi / 180.0
_DELTA_DEFINED_DEG = 5.0




class _FloatMath:
    """The few operations of the task code on Python floats: one env. A numpy call costs about a
    microsecond whatever its size, a ``math`` call a tenth of that, so the single env's step
    evaluates its observation, errors and rewards as floats (``_ArrayMath`` runs the same
    functions over a batch)."""

    sin, cos, hypot, atan2 = math.sin, math.cos, math.hypot, math.atan2

    @staticmethod
    def where(cond: bool, a: float, b: float) -> float:
        return a if cond else b

    @staticmethod
    def pair(a: float, b: float) -> np.ndarray:
        return np.array((a, b))

    @staticmethod
    def mean_square(v: np.ndarray) -> float:
        """mean(v²) over the last axis of a (4,) action."""
        return float(v @ v) * 0.25


_QUARTERS = np.full(4, 0.25)


class _ArrayMath:
    """:class:`_FloatMath` over numpy arrays with a leading batch axis (the vector env)."""

    sin, cos, hypot, atan2, where = np.sin, np.cos, np.hypot, np.arctan2, np.where
    pair = staticmethod(pair)

    @staticmethod
    def mean_square(v: np.ndarray) -> np.ndarray:
        """mean(v²) over the last axis of (n, 4) actions, as a product (short-axis reductions are slow)."""
        return (v * v) @ _QUARTERS


def _reference_angles(xp: Any, coeffs: Sequence[Any], t: Any) -> tuple[Any, Any]:
    """q_ref(t) = (δ, θ) in rad at time(s) ``t`` for the coefficients of
    :meth:`Reference.coefficients` (floats, or arrays broadcasting against ``t``):
    δ = (c0 + c1·w)·deg, θ = (c2 + c3·w)·deg with w = sin(ω t + φ) — eq. (7) for the suture kind,
    eq. (6) for the bend kind."""
    omega, phase, c0, c1, c2, c3 = coeffs
    wave = xp.sin(omega * t + phase)
    return (c0 + c1 * wave) * _DEG, (c2 + c3 * wave) * _DEG


@dataclass(frozen=True)
class Reference:
    """A joint reference q_ref(t) = (δ_ref, θ_ref) in rad; θ_ref may be negative (bend kind).

    ``suture``: δ = direction + amplitude·sin(2π f t + phase), θ = level (eq. 7 with the
    defaults). ``bend``: δ = direction, θ = amplitude·sin(2π f t + phase) (eq. 6).
    """

    kind: str = "suture"
    amplitude_deg: float = 90.0
    level_deg: float = 60.0
    frequency_hz: float = 0.3  # 0.6π rad/s
    phase_rad: float = 0.0
    direction_deg: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ("suture", "bend"):
            raise ValueError(f"reference kind must be 'suture' or 'bend', got {self.kind!r}")
        for name in ("amplitude_deg", "level_deg", "frequency_hz", "phase_rad", "direction_deg"):
            low = 0.0 if name == "frequency_hz" else -math.inf
            object.__setattr__(self, name, _checked_number(f"reference {name}", getattr(self, name), low=low))

    @classmethod
    def parse(cls, ref: str | Mapping[str, Any] | Reference) -> Reference | str:
        """A Reference from a kind name or a dict; ``"random"`` is returned as is (drawn at reset)."""
        if isinstance(ref, Reference):
            return ref
        if isinstance(ref, str):
            if ref == "random":
                return ref
            if ref == "suture":
                return cls()
            if ref == "bend":
                return cls(kind="bend", amplitude_deg=60.0, level_deg=0.0)
            raise ValueError(f"unknown reference {ref!r}; expected 'suture', 'bend', 'random' or a dict")
        if isinstance(ref, Mapping):
            unknown = set(ref) - set(cls.__dataclass_fields__)
            if unknown:
                raise ValueError(f"unknown reference keys {sorted(unknown)}; known: {sorted(cls.__dataclass_fields__)}")
            base = cls.parse(ref.get("kind", "suture"))
            return Reference(**{**base.__dict__, **ref})
        raise TypeError(f"reference must be a str, a dict or a Reference, got {type(ref).__name__}")

    @classmethod
    def sample(cls, rng: np.random.Generator) -> Reference:
        """A random reference for training: suture- or bend-type, amplitude, level, frequency,
        phase and direction drawn over ranges that contain eqs. (6) and (7)."""
        kind = "suture" if rng.random() < 0.7 else "bend"
        if kind == "suture":
            return cls(
                kind="suture",
                amplitude_deg=float(rng.uniform(20.0, 120.0)),
                level_deg=float(rng.uniform(20.0, 80.0)),
                frequency_hz=float(rng.uniform(0.1, 0.45)),
                phase_rad=float(rng.uniform(0.0, 2 * math.pi)),
                direction_deg=float(rng.uniform(-180.0, 180.0)),
            )
        return cls(
            kind="bend",
            amplitude_deg=float(rng.uniform(15.0, 80.0)),
            level_deg=0.0,
            frequency_hz=float(rng.uniform(0.1, 0.45)),
            phase_rad=float(rng.uniform(0.0, 2 * math.pi)),
            direction_deg=float(rng.uniform(-180.0, 180.0)),
        )

    def coefficients(self) -> tuple[float, float, float, float, float, float]:
        """(ω, φ, c0, c1, c2, c3) of :func:`_reference_angles`: suture δ = direction + amplitude·w,
        θ = level; bend δ = direction, θ = amplitude·w (degrees, w = sin(ω t + φ))."""
        suture = self.kind == "suture"
        return (2 * math.pi * self.frequency_hz, self.phase_rad, self.direction_deg,
                self.amplitude_deg if suture else 0.0, self.level_deg if suture else 0.0,
                0.0 if suture else self.amplitude_deg)

    def q(self, t: np.ndarray | float) -> np.ndarray:
        """q_ref(t) = (δ, θ) in rad, shape t.shape + (2,)."""
        return pair(*_reference_angles(np, self.coefficients(), np.asarray(t, dtype=float)))

    def bending_vector(self, t: np.ndarray | float) -> np.ndarray:
        """b_ref(t) = θ_ref·(cos δ_ref, sin δ_ref) in rad (signed θ gives the opposite side)."""
        return bending_vector(self.q(t))


class _References:
    """The references of a batch of envs: their :meth:`Reference.coefficients` as columns
    ``(n, 1)`` (``coeffs``), so one call of :func:`_reference_angles` gives every env's reference
    at its preview times ``(n, k)``."""

    def __init__(self, refs: Sequence[Reference]) -> None:
        self._table = np.array([r.coefficients() for r in refs], dtype=float)  # (n, 6)
        self.coeffs = tuple(self._table[:, j:j + 1] for j in range(6))  # views: set_rows updates them

    def set_rows(self, rows: np.ndarray, refs: Sequence[Reference]) -> None:
        self._table[rows] = [r.coefficients() for r in refs]

    def q(self, t: np.ndarray) -> np.ndarray:
        """q_ref (rad) at times ``t`` of shape (n, k): shape (n, k, 2)."""
        return pair(*_reference_angles(np, self.coeffs, t))


def _outside_rows(obs: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Bools over the leading axes: which rows of ``obs`` have an entry outside [low, high]. A
    whole-array test first: the per-row reduction over the short last axis runs only when one is."""
    out = obs < low
    out |= obs > high
    return out.any(axis=-1) if out.any() else np.zeros(out.shape[:-1], dtype=bool)


def _wrap(a: Any) -> Any:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _tracking_errors(xp: Any, bx: Any, by: Any, d_ref: Any, th_ref: Any) -> dict[str, Any]:
    """The info terms comparing the joint (bending vector (bx, by), rad) with the reference
    (δ_ref, signed θ_ref): floats for one env (``xp = _FloatMath``), arrays over the envs of a
    batch (``xp = _ArrayMath``)."""
    c, s = xp.cos(d_ref), xp.sin(d_ref)
    err = xp.hypot(bx - th_ref * c, by - th_ref * s) / _DEG
    # a negative bend is the positive bend of the opposite direction
    flip = th_ref < 0
    d = xp.where(flip, d_ref + math.pi, d_ref)
    th = abs(th_ref)
    defined = th >= _DELTA_DEFINED_DEG * _DEG
    along = xp.where(flip, -1.0, 1.0) * (bx * c + by * s)
    delta = xp.atan2(by, bx)
    return {
        "tracking_error_deg": err,
        "delta_error_deg": xp.where(defined, _wrap(delta - d) / _DEG, 0.0),
        "delta_defined": defined,
        "theta_error_deg": (along - th) / _DEG,
        "q_deg": xp.pair(delta / _DEG, xp.hypot(bx, by) / _DEG),
        "q_ref_deg": xp.pair(_wrap(d) / _DEG, th / _DEG),
    }


def _start_pose(b_ref0: np.ndarray, noise: np.ndarray, theta_limit: np.ndarray | float) -> np.ndarray:
    """q0 = (δ, θ) of the start: the reference's bending vector plus the noise, pulled back
    within ``theta_limit`` (rad); batched over the leading axes."""
    b0 = b_ref0 + noise
    theta0 = np.hypot(b0[..., 0], b0[..., 1])
    b0 = b0 * np.where(theta0 > theta_limit, theta_limit / np.maximum(theta0, 1e-300), 1.0)[..., None]
    return joint_from_bending_vector(b0)


def _obs_buffer(batch: tuple[int, ...], n_preview: int) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
    """The float64 observation buffer of shape batch + (20 + 4·(n_preview + 1),) and its views,
    in the order of the observation table: X, Ẋ, pressures, previous action, X_ref (flat), and
    X_ref as batch + (n_preview + 1, 4)."""
    buf = np.zeros(batch + (20 + 4 * (n_preview + 1),))
    ref = buf[..., 20:]
    ref_rows = ref.reshape(batch + (n_preview + 1, 4))  # a view: each env's trailing entries are contiguous
    if not np.shares_memory(ref_rows, buf):
        raise RuntimeError("the preview view of the observation buffer is a copy")
    return buf, (buf[..., 0:4], buf[..., 4:8], buf[..., 8:16], buf[..., 16:20], ref, ref_rows)


def _per_env(v: np.ndarray | float) -> np.ndarray | float:
    """A (possibly per-env) params value against per-env rows [n, k]."""
    return np.asarray(v)[..., None] if np.ndim(v) else v


class WristSutureEnv(CJEnv):
    """Track a suturing rotation with the pneumatic forceps wrist (see the module docstring)."""

    system = "wrist"
    params_class = WristParams
    config_name = "WristSuture"
    eval_protocol = EvalProtocol(
        n_episodes=10,
        seed=1_000,
        env_kwargs={"reference": "suture"},
        primary_metric="rmse_delta_deg",
        higher_is_better=False,
        description="eq. (7) suturing rotation, 10 s, RMSE of delta and theta in degrees",
    )
    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}
    shaping_distance_key = "tracking_error_deg"

    def __init__(
        self,
        *,
        action_mode: str = "valve",
        reference: str | Mapping[str, Any] | Reference = "suture",
        n_preview: int = 3,
        control_frequency: float = 50.0,
        sim_frequency: float = 1000.0,
        tracking_weight: float = 0.1,
        ctrl_weight: float = 0.005,
        rate_weight: float = 0.01,
        init_noise_deg: float = 2.0,
        params: WristParams | None = None,
        backend: str = "analytic",
        backend_kwargs: Mapping[str, Any] | None = None,
        randomization: str | Mapping[str, Any] | None = None,
        render_mode: str | None = None,
    ) -> None:
        if action_mode not in ("valve", "force"):
            raise ValueError(f"action_mode must be 'valve' or 'force', got {action_mode!r}")
        # Python numbers from here on (a float32 frequency would give a float32 time step)
        n_preview = _checked_number("n_preview", n_preview, low=0, integer=True)
        control_frequency = _checked_number("control_frequency", control_frequency, low=0.0, low_open=True)
        # the simulator integrates at steps of at most 2 ms (WristSimulator)
        sim_frequency = _checked_number("sim_frequency", sim_frequency, low=500.0)
        ratio = sim_frequency / control_frequency  # internal steps per control step: a whole number
        if ratio < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ValueError(f"sim_frequency must be a whole multiple of control_frequency (>= 1 x), got "
                             f"sim_frequency={sim_frequency} and control_frequency={control_frequency} Hz")
        for name, w in (("tracking_weight", tracking_weight), ("ctrl_weight", ctrl_weight),
                        ("rate_weight", rate_weight), ("init_noise_deg", init_noise_deg)):
            _checked_number(name, w, low=0.0)
        self._backend_kwargs = {"control_dt": 1.0 / control_frequency, "sim_dt": 1.0 / sim_frequency,
                                **dict(backend_kwargs or {})}
        super().__init__(params=params, backend=backend, backend_kwargs=self._backend_kwargs,
                         randomization=randomization, render_mode=render_mode)
        self.action_mode = action_mode
        self.reference_arg = Reference.parse(reference)
        self.n_preview = int(n_preview)
        self.dt = 1.0 / control_frequency
        self.metadata = {**self.metadata, "render_fps": int(round(control_frequency))}
        self.tracking_weight = float(tracking_weight)
        self.ctrl_weight = float(ctrl_weight)
        self.rate_weight = float(rate_weight)
        self.init_noise = float(init_noise_deg) * _DEG

        self.action_space = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        # bounds from the nominal physics: the rods stay within the stroke, their speed below
        # the terminal speed of the largest force against the viscous term (≈ 280 mm/s), the
        # chambers between vacuum and the simulator's cap
        p = self.nominal_params
        stroke, v_max, p_max = p.stroke, 500.0, 10.0 * (p.supply_pressure + P_ATM)
        low = np.concatenate([np.full(4, -stroke), np.full(4, -v_max), np.full(8, -P_ATM), -np.ones(4),
                              np.full(4 * (self.n_preview + 1), -stroke)])
        high = np.concatenate([np.full(4, stroke), np.full(4, v_max), np.full(8, p_max), np.ones(4),
                               np.full(4 * (self.n_preview + 1), stroke)])
        self.observation_space = spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        self._obs_low = self.observation_space.low.astype(float)
        self._obs_high = self.observation_space.high.astype(float)
        self._preview = self.dt * np.arange(self.n_preview + 1)  # s, the preview times after t
        self._preview_times = tuple(float(tau) for tau in self._preview)
        self._r_ref = float(self.nominal_params.r)  # X_ref = X(q_ref) of the nominal wrist (eq. 2)
        # the observation is assembled in one float64 buffer, then clipped into a fresh float32 array
        self._obs_buf, self._obs_views = _obs_buffer((), self.n_preview)

        self.reference: Reference = Reference() if self.reference_arg == "random" else self.reference_arg
        self._coeffs = self.reference.coefficients()
        self._t = 0.0
        self._step = 0
        self._prev_action = np.zeros(4)
        self._max_force = self.params.max_force
        self._trace: list[np.ndarray] = []  # tip positions (mm) and angles (deg) for the frames
        self._angle_trace: list[tuple[float, ...]] = []

    def __getstate__(self) -> dict[str, Any]:
        # pickle copies views as separate arrays: the observation buffer is made again on load
        state = super().__getstate__()
        del state["_obs_buf"], state["_obs_views"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._obs_buf, self._obs_views = _obs_buffer((), self.n_preview)

    # --- the task (its formulas shared with WristSutureVectorEnv) --------------------------------
    def _observe(self, t: float, prev_action: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        """Observation and tracking info terms of the wrist at time ``t`` (s), in Python floats
        where numpy would spend a call per number (see :class:`_FloatMath`)."""
        be = self.backend
        x, x_dot, pressure, action, ref, _ = self._obs_views
        be.wire_positions(out=x)
        be.wire_velocities(out=x_dot)
        be.gauge_pressures(out=pressure)
        action[...] = prev_action
        # X_ref = r θ (−cos δ, −sin δ, cos δ, sin δ), eq. (2) of the nominal wrist, at each preview time
        r, coeffs, x_ref, now = self._r_ref, self._coeffs, [], None
        for tau in self._preview_times:
            delta, theta = _reference_angles(_FloatMath, coeffs, t + tau)
            rc, rs = r * theta * math.cos(delta), r * theta * math.sin(delta)
            x_ref += (-rc, -rs, rc, rs)
            now = now or (delta, theta)  # the reference at t (tau = 0)
        ref[...] = x_ref
        # a reference beyond the stroke (a user dict asking for it) is shown at the stroke, a rod
        # faster than the bound at the bound: info["obs_clipped"] says so
        clipped = bool(_outside_rows(self._obs_buf, self._obs_low, self._obs_high))
        np.maximum(self._obs_buf, self._obs_low, out=self._obs_buf)
        obs = np.minimum(self._obs_buf, self._obs_high, out=np.empty(self._obs_buf.shape, np.float32))
        bx, by = be.bending_vector().tolist()
        info = _tracking_errors(_FloatMath, bx, by, *now)
        info["t"] = t
        info["obs_clipped"] = clipped
        return obs, info

    def _reward_terms(self, xp: Any, tracking_error_deg: Any, a: np.ndarray, prev_action: np.ndarray) -> dict:
        """The reward terms (see ## Rewards): floats (``xp = _FloatMath``) or per-env arrays."""
        return {
            "reward_tracking": -self.tracking_weight * tracking_error_deg,
            "reward_ctrl": -self.ctrl_weight * xp.mean_square(a),
            "reward_rate": -self.rate_weight * xp.mean_square(a - prev_action),
        }

    def _command(self, a: np.ndarray, max_force: np.ndarray | float) -> np.ndarray:
        """The backend command of clipped actions: spool commands, or force references (N)."""
        return a if self.action_mode == "valve" else a * max_force

    def _errors(self) -> dict[str, Any]:
        """The tracking info terms now (as in the step info)."""
        return self._observe(self._t, self._prev_action)[1]

    # --- gym API ----------------------------------------------------------------------------
    def _reference_for_episode(self, options: Mapping[str, Any] | None) -> Reference | str:
        options = dict(options or {})
        ref_arg = Reference.parse(options.pop("reference")) if "reference" in options else self.reference_arg
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}; known: ['reference']")
        return ref_arg

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        randomized = self._begin_episode()
        ref_arg = self._reference_for_episode(options)
        self.reference = Reference.sample(self.np_random) if ref_arg == "random" else ref_arg
        self._coeffs = self.reference.coefficients()
        self._t, self._step = 0.0, 0
        self._prev_action = np.zeros(4)
        self._max_force = self.params.max_force
        noise = self.np_random.uniform(-self.init_noise, self.init_noise, 2)
        q0 = _start_pose(self.reference.bending_vector(0.0), noise, 0.98 * self.params.theta_max)
        self.backend.reset(q=q0)
        obs, info = self._observe(self._t, self._prev_action)
        self._trace, self._angle_trace = [], []
        if self.render_mode is not None:
            self._record_frame_data(info)
        info["randomized"] = randomized
        info["reference"] = dict(self.reference.__dict__)
        return obs, info

    def step(self, action: np.ndarray):
        try:
            a = np.array(action, dtype=float)  # a copy: it is kept as the previous action
        except (TypeError, ValueError):
            raise ValueError(f"action must be 4 numbers, shape (4,), got {action!r}") from None
        if a.shape != (4,):
            raise ValueError(f"action must have shape (4,) (one value per cylinder), got shape {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"action must be finite, got {a}")
        np.minimum(np.maximum(a, -1.0, out=a), 1.0, out=a)  # as documented: clipped into the space
        self.backend.step(self._command(a, self._max_force), mode=self.action_mode)
        self._step += 1
        self._t = self._step * self.dt
        obs, info = self._observe(self._t, a)
        info.update(self._reward_terms(_FloatMath, info["tracking_error_deg"], a, self._prev_action))
        self._prev_action = a
        if self.render_mode is not None:
            self._record_frame_data(info)
        return obs, info["reward_tracking"] + info["reward_ctrl"] + info["reward_rate"], False, False, info

    # --- evaluation ---------------------------------------------------------------------
    def episode_metrics(self, infos: Sequence[Mapping[str, Any]]) -> dict[str, float]:
        """RMSE (deg) of δ (where defined), θ and the bending-vector error; max error (deg)."""
        if not infos:
            return {}
        e = np.array([i["tracking_error_deg"] for i in infos])
        th = np.array([i["theta_error_deg"] for i in infos])
        d = np.array([i["delta_error_deg"] for i in infos if i["delta_defined"]])
        out = {
            "rmse_theta_deg": float(np.sqrt(np.mean(th**2))),
            "rmse_tracking_deg": float(np.sqrt(np.mean(e**2))),
            "max_tracking_error_deg": float(np.max(e)),
        }
        if d.size:
            out["rmse_delta_deg"] = float(np.sqrt(np.mean(d**2)))
        return out

    # --- rendering ----------------------------------------------------------------------
    _FRAME_SIZE = (720, 480)  # px: the 3D view (left) and the angle traces (right)

    def _tip_points(self, q: np.ndarray) -> np.ndarray:
        from cj_envs.rendering import constant_curvature_arc

        delta, theta = float(q[0]), float(q[1])
        if theta < 0:
            delta, theta = delta + math.pi, -theta
        return constant_curvature_arc(self.params.L, theta, delta)

    def _record_frame_data(self, info: Mapping[str, Any]) -> None:
        """What the frames draw of the episode so far: the tip trail and the angles (deg)."""
        self._trace.append(self._tip_points(self.backend.joint_position())[-1])
        self._angle_trace.append((info["t"], *info["q_deg"], *info["q_ref_deg"]))

    def _trace_horizon(self) -> float:
        """The time axis of the angle traces (s): the episode's length, doubled when it is passed."""
        steps = getattr(self.spec, "max_episode_steps", None) or 500
        horizon = steps * self.dt
        while horizon < self._t:
            horizon *= 2
        return horizon

    def _make_scene(self, canvas: Any) -> None:
        """The figure's artists, made on the first frame; later frames update their data."""
        from matplotlib.lines import Line2D

        from cj_envs.rendering import TextFields

        ax = canvas.ax
        ax.set_position([-0.03, 0.1, 0.68, 0.8])
        L = self.nominal_params.L
        ax.set_xlim(-L, L)
        ax.set_ylim(-L, L)
        ax.set_zlim(-12, L + 8)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_zlabel("z (mm)")
        ax.plot([0, 0], [0, 0], [-12, 0], color="k", lw=8)  # the 10 mm shaft
        empty = np.zeros((0, 3))
        canvas.animate("trail", ax.plot(*empty.T, color="tab:blue", lw=1, alpha=0.4)[0])
        canvas.animate("reference", ax.plot(*empty.T, "--", color="tab:orange", lw=2)[0])
        canvas.animate("reference_tip", ax.plot(*empty.T, "o", color="tab:orange", ms=8)[0])
        canvas.animate("wrist", ax.plot(*empty.T, color="tab:blue", lw=5)[0])
        canvas.animate("jaw", ax.plot(*empty.T, color="dimgray", lw=4)[0])
        canvas.animate("needle", ax.plot(*empty.T, color="silver", lw=2)[0])
        ax.legend(handles=[
            Line2D([], [], color="tab:blue", lw=5, label="wrist (L = 20 mm)"),
            Line2D([], [], color="tab:orange", ls="--", marker="o", lw=2, label="reference pose q_ref(t)"),
            Line2D([], [], color="dimgray", lw=4, label="gripper jaw"),
            Line2D([], [], color="silver", lw=2, label="needle"),
            Line2D([], [], color="tab:blue", lw=1, alpha=0.5, label="tip trail"),
        ], loc="upper left", fontsize=7.5, frameon=False)
        # the angles against their references over the episode
        panel = canvas.add_axes("angles", [0.7, 0.13, 0.28, 0.7])
        panel.set_xlim(0.0, self._trace_horizon())
        panel.set_ylim(-185.0, 185.0)
        panel.set_yticks([-180, -90, 0, 90, 180])
        panel.set_xlabel("t (s)")
        panel.set_ylabel("angle (deg)")
        panel.grid(alpha=0.3)
        panel.tick_params(labelsize=8)
        # the references dashed in a darker shade, over the wider joint angles
        for name, colour, style, lw, label in (
                ("delta", "tab:purple", "-", 2.5, "δ"), ("theta", "tab:green", "-", 2.5, "θ"),
                ("delta_ref", "indigo", "--", 1.2, "δ_ref"), ("theta_ref", "darkgreen", "--", 1.2, "θ_ref")):
            canvas.animate(name, panel.plot([], [], style, color=colour, lw=lw, label=label)[0])
        panel.legend(handles=[canvas.artists[k] for k in ("delta", "delta_ref", "theta", "theta_ref")],
                     loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=4, fontsize=7.5, frameon=False,
                     handlelength=1.5, columnspacing=0.8)
        TextFields(canvas, "title", "t = {t:5.2f} s   δ = {delta:6.1f}° (ref {delta_ref:6.1f}°)   "
                   "θ = {theta:5.1f}° (ref {theta_ref:5.1f}°)\n"
                   f"tracking error |b − b_ref| = {{error:5.1f}}°   ({self.action_mode} commands)", fontsize=9.5)

    def _render_frame(self) -> np.ndarray:
        from cj_envs.rendering import set_line_3d

        mujoco_render = getattr(self.backend, "render", None)
        if self.backend_name == "mujoco" and callable(mujoco_render):
            # MuJoCo's own 3D frame, with the reference pose's tip as its orange marker
            return mujoco_render(640, 480, target=self._tip_points(self.reference.q(self._t))[-1])
        canvas = self._get_canvas(projection="3d", size=self._FRAME_SIZE)
        if not canvas.has_scene:
            self._make_scene(canvas)
        art = canvas.artists
        arc = self._tip_points(self.backend.joint_position())
        ref = self._tip_points(self.reference.q(self._t))
        set_line_3d(art["reference"], ref)
        set_line_3d(art["reference_tip"], ref[-1])
        set_line_3d(art["wrist"], arc)
        # gripper jaw and needle along the tip tangent
        tangent = arc[-1] - arc[-2]
        tangent /= np.linalg.norm(tangent)
        jaw = np.stack([arc[-1], arc[-1] + 6.0 * tangent])
        set_line_3d(art["jaw"], jaw)
        side = np.cross(tangent, [0.0, 0.0, 1.0])
        side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-6 else np.array([1.0, 0.0, 0.0])
        ang = np.linspace(0, np.pi, 20)
        centre = jaw[1] + 4.0 * side
        set_line_3d(art["needle"], centre + 4.0 * (-np.cos(ang)[:, None] * side + np.sin(ang)[:, None] * tangent))
        set_line_3d(art["trail"], np.array(self._trace) if len(self._trace) > 1 else np.zeros((0, 3)))
        horizon = self._trace_horizon()
        if canvas.axes["angles"].get_xlim()[1] < horizon:
            canvas.axes["angles"].set_xlim(0.0, horizon)
            canvas.invalidate()
        trace = np.array(self._angle_trace).reshape(-1, 5)
        t = trace[:, 0]
        for k, name in enumerate(("delta", "theta", "delta_ref", "theta_ref"), start=1):
            y = trace[:, k].copy()
            if name.startswith("delta"):
                y[1:][np.abs(np.diff(y)) > 180.0] = np.nan  # no line across the ±180° wrap
            art[name].set_data(t, y)
        e = self._errors()
        canvas.texts["title"].set(t=self._t, delta=e["q_deg"][0], delta_ref=e["q_ref_deg"][0], theta=e["q_deg"][1],
                                  theta_ref=e["q_ref_deg"][1], error=e["tracking_error_deg"])
        return canvas.frame()


class WristSutureVectorEnv(CJVectorEnv):
    """``num_envs`` copies of :class:`WristSutureEnv` stepped in batched numpy.

    One :class:`~cj_envs.backends.wrist.AnalyticWristBackend` holds every wrist (a state of
    batch shape ``(num_envs,)``, on the engine of ``backend_kwargs``); under randomization it
    integrates each env with its own params (the stacked params of the envs' draws, whose rows
    :func:`~cj_envs.models._params.update_stacked` rewrites for the envs that reset).
    Observation, reward and info are the single env's formulas (:func:`_reference_angles`, :func:`_tracking_errors` and
    ``WristSutureEnv._reward_terms``) evaluated over the batch (``_ArrayMath`` instead of Python
    floats) into preallocated buffers; ``tests/test_vector_wrist.py`` checks the two against
    each other. Env ``i`` draws, at its reset and from its own generator, in the single env's
    order: its params, then its reference (``reference="random"``), then its start offset.
    ``reset(options={"reference": ...})`` sets the reference of the envs being reset. Reset
    infos are returned as columns.
    """

    single_env_class = WristSutureEnv

    def _setup(self) -> None:
        env: WristSutureEnv = self.template
        if env.backend_name != "analytic":
            raise ValueError(f"WristSutureVectorEnv runs the analytic backend only, got backend={env.backend_name!r}")
        from cj_envs.backends.wrist import AnalyticWristBackend

        n = self.num_envs
        self.backend = AnalyticWristBackend(env.nominal_params, **env._backend_kwargs)
        self._params: list[WristParams] = [env.nominal_params] * n
        self._stacked: WristParams = env.nominal_params  # the params of every env, as one stacked object
        ref = env.reference
        self._references: list[Reference] = [ref] * n
        self._refs = _References([ref] * n)
        self._steps = np.zeros(n, dtype=np.int64)
        self._prev_action = np.zeros((n, 4))
        self._max_force: np.ndarray | float = env.nominal_params.max_force
        self._obs_buf, self._obs_views = _obs_buffer((n,), env.n_preview)
        self._obs32 = np.empty(self._obs_buf.shape, np.float32)  # the base class copies what step returns

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()  # pickle copies views as separate arrays: the buffer is made again on load
        del state["_obs_buf"], state["_obs_views"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._obs_buf, self._obs_views = _obs_buffer((self.num_envs,), self.template.n_preview)

    def _observe(self, t: np.ndarray, prev_action: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Observations (float32, (n, obs)) and tracking info terms of every env at times ``t``
        (s, (n,)): ``WristSutureEnv._observe`` over the batch."""
        env: WristSutureEnv = self.template
        be = self.backend
        x, x_dot, pressure, action, _, ref = self._obs_views
        be.wire_positions(out=x)
        be.wire_velocities(out=x_dot)
        be.gauge_pressures(out=pressure)
        action[...] = prev_action
        delta, theta = _reference_angles(_ArrayMath, self._refs.coeffs, t[:, None] + env._preview)  # (n, k)
        # X_ref = r θ (−cos δ, −sin δ, cos δ, sin δ), eq. (2) of the nominal wrist
        r_theta = theta * env._r_ref
        np.multiply(r_theta, np.cos(delta), out=ref[..., 2])
        np.multiply(r_theta, np.sin(delta), out=ref[..., 3])
        np.negative(ref[..., 2], out=ref[..., 0])
        np.negative(ref[..., 3], out=ref[..., 1])
        clipped = _outside_rows(self._obs_buf, env._obs_low, env._obs_high)
        np.maximum(self._obs_buf, env._obs_low, out=self._obs_buf)
        obs = np.minimum(self._obs_buf, env._obs_high, out=self._obs32)
        b = be.bending_vector()
        info = _tracking_errors(_ArrayMath, b[:, 0], b[:, 1], delta[:, 0], theta[:, 0])
        info["t"] = t
        info["obs_clipped"] = clipped
        return obs, info

    def _reset_envs(self, idx: np.ndarray, options: dict[str, Any]) -> tuple[np.ndarray, dict[str, Any]]:
        env: WristSutureEnv = self.template
        ref_arg = env._reference_for_episode(options)
        draws, refs, noise = [], [], np.empty((idx.size, 2))
        for j, i in enumerate(idx):
            rng = self.rngs[i]
            params, draw = self.draw_params(int(i))
            self._params[i] = params
            draws.append(draw)
            refs.append(Reference.sample(rng) if ref_arg == "random" else ref_arg)
            noise[j] = rng.uniform(-env.init_noise, env.init_noise, 2)
        for i, ref in zip(idx, refs, strict=True):
            self._references[i] = ref
        self._refs.set_rows(idx, refs)
        if self.randomizer.active:  # only the rows of the envs being reset are restacked
            stacked = update_stacked(self._stacked, idx, [self._params[i] for i in idx], self.num_envs)
            self._stacked = stacked
            self.backend.set_params(stacked)
            self._max_force = _per_env(stacked.max_force)
        theta_max = np.array([self._params[i].theta_max for i in idx])
        b_ref0 = bending_vector(self._refs.q(np.zeros((self.num_envs, 1)))[idx, 0])
        q0 = _start_pose(b_ref0, noise, 0.98 * theta_max)
        if idx.size == self.num_envs:
            self.backend.reset(q=q0)
        else:
            self.backend.reset(q=q0, rows=idx)
        self._steps[idx] = 0
        self._prev_action[idx] = 0.0
        obs, info = self._observe(self._steps * env.dt, self._prev_action)
        columns: dict[str, Any] = {k: v[idx] for k, v in info.items()}
        columns["randomized"] = draws
        columns["reference"] = [dict(r.__dict__) for r in refs]
        return obs[idx], columns

    def _step_envs(self, actions: np.ndarray, active: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
        env: WristSutureEnv = self.template
        a = np.clip(actions, -1.0, 1.0)
        # envs about to be reset step too (their result is dropped); nothing here draws
        self.backend.step(env._command(a, self._max_force), mode=env.action_mode)
        self._steps += 1
        obs, info = self._observe(self._steps * env.dt, a)
        terms = env._reward_terms(_ArrayMath, info["tracking_error_deg"], a, self._prev_action)
        info.update(terms)
        self._prev_action = a
        reward = terms["reward_tracking"] + terms["reward_ctrl"] + terms["reward_rate"]
        return obs, reward, np.zeros(self.num_envs, dtype=bool), info
