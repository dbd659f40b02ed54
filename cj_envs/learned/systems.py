"""What a learned estimator of each system learns: its inputs, its outputs and how samples of
them are drawn from the analytic model (pure numpy; no torch here).

A :class:`SystemSpec` names

* the **actuation** inputs (physical units) and the **params fields** the ``wide`` randomization
  preset of the system's env moves (the network sees their values, so a randomized env is served
  by the same estimator);
* the **outputs** (points in mm and unit vectors), and which of them are positions, for the
  error metrics;
* ``sample(rng, n)``: ``n`` independent samples (points) or sequences (the notched tube, whose
  friction makes the shape depend on the path: loading and unloading), from the analytic model;
* ``features(actuation, params)``: the network's input row(s), which may hold exact physics the
  network need not learn (the hybrid arm's guide-tube transmission).

Systems: ``hybrid_arm`` (points), ``notched_tube`` (sequences), ``helical`` and ``helical_series``
(points: signed cable-pair tensions → tip position, tip axis, bending angles and compressions).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from cj_envs.models._params import stack_params
from cj_envs.randomization import Randomizer

__all__ = ["SystemSpec", "SYSTEMS", "get_system", "param_fields", "param_matrix", "structure_of", "params_domain"]


def _preset_fields(params: Any, config_name: str, preset: str = "wide") -> tuple[Randomizer, tuple[str, ...]]:
    """The randomizer of ``preset`` and the params fields it moves (groups expanded), in spec order."""
    r = Randomizer.from_arg(preset, params, config_name)
    groups = getattr(type(params), "RANDOMIZATION_GROUPS", {})
    fields: list[str] = []
    for name in r.spec:
        for f in groups.get(name, (name,)):
            if f not in fields:
                fields.append(f)
    return r, tuple(fields)


def param_matrix(params_seq: Sequence[Any] | Any, fields: Sequence[str], n: int | None = None) -> np.ndarray:
    """(n, len(fields)) float64: the values of ``fields`` of each params object of ``params_seq``,
    or of one (possibly :func:`stack_params`-batched) params object broadcast to ``n`` rows."""
    if isinstance(params_seq, (list, tuple)):
        return np.array([[float(getattr(p, f)) for f in fields] for p in params_seq], dtype=float)
    rows = 1 if n is None else int(n)
    cols = [np.broadcast_to(np.asarray(getattr(params_seq, f), dtype=float), (rows,)) for f in fields]
    return np.stack(cols, axis=-1) if cols else np.zeros((rows, 0))


def params_domain(params: Any, config_name: str, preset: str = "wide") -> np.ndarray:
    """(P, 2): the [low, high] each params field of the preset can take (group factors and
    relative fields times the nominal value), the training range of the params inputs."""
    from cj_envs.randomization import _support

    r, fields = _preset_fields(params, config_name, preset)
    groups = getattr(type(params), "RANDOMIZATION_GROUPS", {})
    lo = {f: float(getattr(params, f)) for f in fields}
    hi = dict(lo)
    for name, d in r.spec.items():
        sup = [float(v) for v in _support(d)]
        for f in groups.get(name, (name,)):
            if name in groups or d.get("relative"):
                vals = [float(getattr(params, f)) * v for v in sup]
            else:
                vals = sup
            lo[f], hi[f] = min(vals), max(vals)
    return np.array([[lo[f], hi[f]] for f in fields])


_NOMINAL: dict[str, Any] = {}


@dataclasses.dataclass(frozen=True)
class SystemSpec:
    """One system's learning problem (module docstring)."""

    name: str
    #: the env whose ``wide`` preset gives the params ranges (configs/randomization/<name>.yml)
    config_name: str
    params_class: type
    #: "points" (independent samples, an MLP) or "sequences" (paths from rest, a GRU)
    kind: str
    actuation_names: tuple[str, ...]
    #: the params fields the ``wide`` preset moves (of the nominal params)
    param_names: tuple[str, ...]
    feature_names: tuple[str, ...]
    output_names: tuple[str, ...]
    #: (start, stop) column ranges of ``outputs`` that are points (x, y, z) in mm
    position_slices: tuple[tuple[int, int], ...]
    #: (start, stop) of the tip position (x, y, z) mm in ``outputs``
    tip_slice: tuple[int, int]
    #: structure fields (integers, tuples) a checkpoint must match
    structure_fields: tuple[str, ...]
    #: the manipulator's length (mm) that errors are quoted as a percentage of
    length_of: Callable[[Any], float]
    sample_fn: Callable[..., dict[str, np.ndarray]]
    features_fn: Callable[..., np.ndarray]
    #: (A, 2) [low, high] of each actuation input that :meth:`sample` draws, for nominal params
    actuation_domain_fn: Callable[[Any], np.ndarray] | None = None
    #: sequence length of a sample (sequences only)
    steps: int = 1

    def domain(self, params: Any | None = None) -> dict[str, np.ndarray]:
        """The training ranges: ``actuation`` (A, 2) and ``params`` (P, 2)."""
        p = self.nominal() if params is None else params
        return {"actuation": self.actuation_domain_fn(p), "params": params_domain(p, self.config_name)}

    def nominal(self) -> Any:
        """The system's nominal params (one object, made once)."""
        p = _NOMINAL.get(self.name)
        if p is None:
            p = _NOMINAL[self.name] = self.params_class()
        return p

    def fields(self, params: Any | None = None) -> tuple[str, ...]:
        """The params fields the network sees (those the ``wide`` preset moves; of the nominal
        params unless ``params`` are given)."""
        if params is None:
            return self.param_names
        return _preset_fields(params, self.config_name)[1]

    def sample(self, rng: np.random.Generator, n: int, params: Any | None = None) -> dict[str, np.ndarray]:
        """``n`` samples drawn with ``rng``: ``actuation``, ``params`` (values of :meth:`fields`),
        ``outputs`` and ``converged`` (with a time axis after the first for sequences)."""
        return self.sample_fn(self, rng, int(n), self.nominal() if params is None else params)

    def features(self, actuation: np.ndarray, params_values: np.ndarray) -> np.ndarray:
        """Network inputs (..., F) of actuations (..., A) and params values (..., P) (broadcast)."""
        return self.features_fn(self, np.asarray(actuation, dtype=float), np.asarray(params_values, dtype=float))


def structure_of(spec: SystemSpec, params: Any) -> dict[str, Any]:
    """The structure (shape-defining fields) of ``params`` as plain lists/ints, for checkpoints."""
    out = {}
    for f in spec.structure_fields:
        v = getattr(params, f)
        out[f] = [float(x) if isinstance(x, float) else int(x) for x in v] if isinstance(v, tuple) else v
    return out


def param_fields(spec: SystemSpec) -> tuple[str, ...]:
    return spec.fields()


# =============================================================================================
# hybrid arm: motor tensions, pitch, roll -> disk frames (the tip frame follows by the rigid wrist)
# =============================================================================================

#: per disk: position (3, mm, relative to the base plate at insertion 0), z axis (3), x axis (3)
ARM_PER_DISK = 9


def _arm_sample(spec: SystemSpec, rng: np.random.Generator, n: int, nominal: Any) -> dict[str, np.ndarray]:
    """Independent equilibria (gravity on, no tip load, PCC kinematics): motor tensions uniform in
    [pretension, 50 N] (the reach env's range), pitch uniform within ±90°, roll within ±180°,
    grip 0, insertion 0 (insertion only translates the arm along z: added back at inference),
    params drawn from the ``wide`` preset."""
    from cj_envs.models.hybrid_arm import solve_statics_batch, transmitted_tension

    r, fields = _preset_fields(nominal, spec.config_name)
    plist = [r.sample(rng)[0] for _ in range(n)]
    params = stack_params(plist)
    m = nominal.n_shafts
    tensions = rng.uniform(nominal.pretension, 50.0, (n, m))
    pitch = rng.uniform(-nominal.pitch_limit, nominal.pitch_limit, n)
    roll = rng.uniform(-nominal.roll_limit, nominal.roll_limit, n)
    wrist = np.stack([pitch, roll, np.zeros(n)], axis=-1)
    sol = solve_statics_batch(transmitted_tension(tensions, params), params, wrist=wrist, insertion=0.0)
    frames = sol.disk_frames[:, 1:]  # (n, units, 4, 4)
    base = np.asarray(params.base_length, dtype=float)
    pos = frames[..., :3, 3].copy()
    pos[..., 2] -= np.broadcast_to(base, (n,))[:, None]
    out = np.concatenate([pos, frames[..., :3, 2], frames[..., :3, 0]], axis=-1).reshape(n, -1)
    act = np.concatenate([tensions, pitch[:, None], roll[:, None]], axis=-1)
    return {"actuation": act, "params": param_matrix(plist, fields), "outputs": out,
            "converged": np.asarray(sol.converged, dtype=bool),
            "tip_frame": sol.tip_frame - _lift(base, n)}


def _lift(base: Any, n: int) -> np.ndarray:
    """(n, 4, 4) with the base length in the z translation (to express frames at insertion 0)."""
    T = np.zeros((n, 4, 4))
    T[:, 2, 3] = np.broadcast_to(np.asarray(base, dtype=float), (n,))
    return T


def _arm_features(spec: SystemSpec, act: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Base tensions (the guide-tube transmission is exact physics, computed, not learned), pitch,
    sin and cos of roll, then the params values."""
    fields = spec.param_names
    m = act.shape[-1] - 2
    if act.shape[:-1] != values.shape[:-1]:
        lead = np.broadcast_shapes(act.shape[:-1], values.shape[:-1])
        act = np.broadcast_to(act, lead + act.shape[-1:])
        values = np.broadcast_to(values, lead + values.shape[-1:])
    nominal = spec.nominal()
    mu, ref, p, wrap = (values[..., fields.index(f), None] if f in fields else float(getattr(nominal, f))
                        for f in ("guide_tube_mu", "guide_tube_tension_ref", "guide_tube_growth_exponent",
                                  "guide_tube_wrap"))
    Q = np.exp(-p * mu * wrap)
    y = (act[..., :m] / ref) ** p
    base = ref * (Q * y / (1.0 + (1.0 - Q) * y)) ** (1.0 / p)
    roll = act[..., m + 1:m + 2]
    return np.concatenate([base, act[..., m:m + 1], np.sin(roll), np.cos(roll), values], axis=-1)


def _arm_spec() -> SystemSpec:
    from cj_envs.models.hybrid_arm import HybridArmParams

    p = HybridArmParams()
    n = p.n_units
    _, fields = _preset_fields(p, "HybridArmReach")
    outputs = tuple(f"disk{j + 1}_{q}" for j in range(n) for q in
                    ("x", "y", "z", "zx", "zy", "zz", "xx", "xy", "xz"))
    positions = tuple((ARM_PER_DISK * j, ARM_PER_DISK * j + 3) for j in range(n))
    return SystemSpec(
        name="hybrid_arm", config_name="HybridArmReach", params_class=HybridArmParams, kind="points",
        actuation_names=tuple(f"tension{k}_N" for k in p.shaft_labels) + ("pitch_rad", "roll_rad"), param_names=fields,
        feature_names=tuple(f"base_tension{k}_N" for k in p.shaft_labels) + ("pitch_rad", "sin_roll", "cos_roll")
        + fields,
        output_names=outputs, position_slices=positions, tip_slice=positions[-1],
        structure_fields=("disks_per_segment", "shaft_angles", "shaft_end_segments", "disk_spacing"),
        length_of=lambda q: float(q.overall_length), sample_fn=_arm_sample, features_fn=_arm_features,
        actuation_domain_fn=lambda q: np.array([[q.pretension, 50.0]] * q.n_shafts
                                               + [[-q.pitch_limit, q.pitch_limit], [-q.roll_limit, q.roll_limit]]),
    )


# =============================================================================================
# notched tube: paths of wire pulls from rest -> tip pose, bending angles, backbone, tensions
# =============================================================================================

TUBE_STEPS = 40
#: the reach env's full pull (1.5 kg · g), N
TUBE_MAX_PULL = 1.5 * 9.80665


def _tube_commands(rng: np.random.Generator, n: int, steps: int) -> np.ndarray:
    """(n, steps, 2) signed commands u in [-1, 1]² covering how the reach env moves the tube: a
    third jump between random set points (the absolute action mode), a third random walks in
    steps of up to 0.1 (the delta mode) and a third ramps to a random peak and back part way
    (the reset's history, then loading and unloading sweeps)."""
    u = np.empty((n, steps, 2))
    kind = rng.integers(0, 3, n)
    for i in range(n):
        if kind[i] == 0:
            hold = rng.integers(1, 6)
            pts = rng.uniform(-1, 1, (steps // hold + 1, 2))
            u[i] = np.repeat(pts, hold, axis=0)[:steps]
        elif kind[i] == 1:
            walk = np.cumsum(rng.uniform(-0.1, 0.1, (steps, 2)) + rng.uniform(-0.05, 0.05, 2), axis=0)
            u[i] = np.clip(walk + rng.uniform(-0.5, 0.5, 2), -1, 1)
        else:
            t = np.linspace(0, 1, steps)
            turns = np.sort(rng.uniform(0, 1, 3))
            vals = rng.uniform(-1, 1, (5, 2))
            vals[0] = 0.0
            knots = np.concatenate([[0.0], turns, [1.0]])
            u[i] = np.stack([np.interp(t, knots, vals[:, k]) for k in range(2)], axis=-1)
    return u


def _tube_pulls(u: np.ndarray, params: Any) -> np.ndarray:
    """Wire pulls (..., W) N of signed commands (..., 2), as the reach env maps them (pretension 0)."""
    from cj_envs.envs.notched_tube_reach import axis_wires

    wires = axis_wires(params)
    pulls = np.zeros(u.shape[:-1] + (params.n_wires,))
    pulls[..., wires[0]] = TUBE_MAX_PULL * np.maximum(u[..., 0], 0)
    pulls[..., wires[1]] = TUBE_MAX_PULL * np.maximum(-u[..., 0], 0)
    pulls[..., wires[2]] = TUBE_MAX_PULL * np.maximum(u[..., 1], 0)
    pulls[..., wires[3]] = TUBE_MAX_PULL * np.maximum(-u[..., 1], 0)
    return pulls


def _tube_outputs(state: Any) -> np.ndarray:
    B = state.tip_position.shape[0]
    return np.concatenate([state.tip_position, state.tip_pose[:, :3, 2], state.tip_pose[:, :3, 0],
                           state.bending_angles, state.backbone.reshape(B, -1),
                           state.segment_tension.reshape(B, -1)], axis=-1)


def _tube_sample(spec: SystemSpec, rng: np.random.Generator, n: int, nominal: Any) -> dict[str, np.ndarray]:
    """``n`` paths of ``spec.steps`` quasi-static steps from rest (numba engine when installed)."""
    from cj_envs.models.notched_tube import prepare_statics, resolve_engine, solve_statics

    r, fields = _preset_fields(nominal, spec.config_name)
    plist = [r.sample(rng)[0] for _ in range(n)]
    params = stack_params(plist)
    u = _tube_commands(rng, n, spec.steps)
    pulls = _tube_pulls(u, nominal)
    engine = resolve_engine("auto")
    setup = prepare_statics(params, (n,), None)
    state = None
    outs, conv = [], []
    for t in range(spec.steps):
        new = solve_statics(pulls[:, t], params, state, tol=1e-9, max_iter=100, engine=engine, setup=setup)
        outs.append(_tube_outputs(new))
        conv.append(np.asarray(new.converged, dtype=bool))
        state = new
    return {"actuation": pulls, "params": param_matrix(plist, fields), "outputs": np.stack(outs, axis=1),
            "converged": np.stack(conv, axis=1)}


def _tube_features(spec: SystemSpec, act: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Wire pulls (N) then the params values."""
    lead = np.broadcast_shapes(act.shape[:-1], values.shape[:-1])
    return np.concatenate([np.broadcast_to(act, lead + act.shape[-1:]),
                           np.broadcast_to(values, lead + values.shape[-1:])], axis=-1)


def _tube_spec() -> SystemSpec:
    from cj_envs.models.notched_tube import NotchedTubeParams

    p = NotchedTubeParams()
    W, nb = p.n_wires, p.n_beams
    _, fields = _preset_fields(p, "NotchedTubeReach")
    outputs = (("tip_x", "tip_y", "tip_z", "zx", "zy", "zz", "xx", "xy", "xz", "bend_xz", "bend_yz")
               + tuple(f"backbone{k}_{q}" for k in range(2 * nb + 2) for q in "xyz")
               + tuple(f"tension_w{w}_g{g}" for w in range(W) for g in range(nb)))
    positions = ((0, 3),) + tuple((11 + 3 * k, 14 + 3 * k) for k in range(2 * nb + 2))
    return SystemSpec(
        name="notched_tube", config_name="NotchedTubeReach", params_class=NotchedTubeParams, kind="sequences",
        actuation_names=tuple(f"pull_w{w}_N" for w in range(W)), param_names=fields,
        feature_names=tuple(f"pull_w{w}_N" for w in range(W)) + fields, output_names=outputs,
        position_slices=positions, tip_slice=(0, 3),
        structure_fields=("n_beams", "wire_angles", "wire_anchor_rings"),
        length_of=lambda q: float(q.tube_length - q.base_length), sample_fn=_tube_sample,
        features_fn=_tube_features, steps=TUBE_STEPS,
        actuation_domain_fn=lambda q: np.array([[0.0, TUBE_MAX_PULL]] * q.n_wires),
    )


# =============================================================================================
# helical joint (and the two-joint series): signed cable tensions -> tip pose
# =============================================================================================

#: the helical reach envs' ``max_force`` (N): the signed tension of each cable pair is within it
HELICAL_MAX_FORCE = 30.0


def _helical_sample(spec: SystemSpec, rng: np.random.Generator, n: int, nominal: Any) -> dict[str, np.ndarray]:
    """Equilibria under signed pair tensions uniform in ±``HELICAL_MAX_FORCE`` (the force action
    mode's range; a pair's sign picks its cable), params from the ``wide`` preset, no tip load."""
    from cj_envs.models import helical_joint as hj

    r, fields = _preset_fields(nominal, spec.config_name)
    plist = [r.sample(rng)[0] for _ in range(n)]
    k = len(spec.actuation_names)
    forces = rng.uniform(-HELICAL_MAX_FORCE, HELICAL_MAX_FORCE, (n, k))
    solve = hj.joint_statics if k == 2 else hj.series_statics
    st = solve(forces, stack_params(plist))
    theta = np.asarray(st.theta, dtype=float).reshape(n, -1)
    comp = np.asarray(st.compression, dtype=float).reshape(n, -1)
    out = np.concatenate([st.tip_position, st.tip_axis, theta, comp], axis=-1)
    ok = np.all(np.isfinite(out), axis=-1)
    return {"actuation": forces, "params": param_matrix(plist, fields), "outputs": out, "converged": ok}


def _plain_features(spec: SystemSpec, act: np.ndarray, values: np.ndarray) -> np.ndarray:
    """The actuation then the params values."""
    if act.shape[:-1] != values.shape[:-1]:
        lead = np.broadcast_shapes(act.shape[:-1], values.shape[:-1])
        act, values = np.broadcast_to(act, lead + act.shape[-1:]), np.broadcast_to(values, lead + values.shape[-1:])
    return np.concatenate([act, values], axis=-1)


def _helical_spec(series: bool) -> SystemSpec:
    from cj_envs.models.helical_joint import HelicalJointParams, HelicalSeriesParams

    cls, config = (HelicalSeriesParams, "HelicalReach2") if series else (HelicalJointParams, "HelicalReach")
    p = cls()
    _, fields = _preset_fields(p, config)
    act = ("fx_N", "fy_N", "fx_distal_N", "fy_distal_N") if series else ("fx_N", "fy_N")
    joints = ("proximal", "distal") if series else ("",)
    outputs = (("tip_x", "tip_y", "tip_z", "axis_x", "axis_y", "axis_z")
               + tuple(f"theta{'_' + j if j else ''}" for j in joints)
               + tuple(f"compression{'_' + j if j else ''}" for j in joints))
    if series:
        length, structure = (lambda q: float(q.proximal.l_0 + q.distal.l_0 + q.spacer_length)), ("spacer_length",)
    else:
        length, structure = (lambda q: float(q.l_0)), ("D_o", "D_I", "pitch", "N", "l_0", "hole")
    return SystemSpec(
        name="helical_series" if series else "helical", config_name=config, params_class=cls, kind="points",
        actuation_names=act, param_names=fields, feature_names=act + fields, output_names=outputs,
        position_slices=((0, 3),), tip_slice=(0, 3), structure_fields=structure, length_of=length,
        sample_fn=_helical_sample, features_fn=_plain_features,
        actuation_domain_fn=lambda q: np.array([[-HELICAL_MAX_FORCE, HELICAL_MAX_FORCE]] * len(act)),
    )


_FACTORIES: dict[str, Callable[[], SystemSpec]] = {
    "hybrid_arm": _arm_spec, "notched_tube": _tube_spec,
    "helical": lambda: _helical_spec(False), "helical_series": lambda: _helical_spec(True),
}
#: the systems with a learned estimator
SYSTEMS: tuple[str, ...] = tuple(_FACTORIES)
_CACHE: dict[str, SystemSpec] = {}


def get_system(name: str) -> SystemSpec:
    """The :class:`SystemSpec` of ``name`` (one of :data:`SYSTEMS`); ValueError otherwise."""
    if name not in _FACTORIES:
        raise ValueError(f"no learned estimator for system {name!r}; systems: {', '.join(SYSTEMS)}")
    if name not in _CACHE:
        _CACHE[name] = _FACTORIES[name]()
    return _CACHE[name]

