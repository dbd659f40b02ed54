"""The task code of ``LatticeShape`` (observation, errors, reward) compiled with numba, for
the envs whose backend runs the numba engine (``backend_kwargs={"engine": "numba" | "auto"}``).

numba is optional (the ``fast`` extra); this module imports it at the top and is imported only
by an env whose backend already uses numba.

:func:`score_rows` is a *mirror* of ``LatticeShapeEnv._observe``, ``_errors_batch``,
``_reward_terms`` and ``_reward_sum`` (the numpy reference, which the env keeps using for
resets and for any other backend), row by row, the formulas in the same order.
``tests/test_lattice_numba.py`` runs the env on both engines and requires the same observations,
rewards and infos: change the task in both places.
"""

from __future__ import annotations

import math

import numba
import numpy as np

# the task constants, one float array (argument ``task``)
TASK_NAMES = ("goal", "observe_vertices", "max_tendon_mm", "tendon_force_max", "position_tolerance_mm",
              "normal_tolerance_deg", "vertex_tolerance_mm", "normal_weight_mm", "error_weight", "energy_weight",
              "time_weight", "success_bonus", "temperature_scale")
(T_GOAL, T_OBSERVE_VERTICES, T_MAX_TENDON, T_FMAX, T_POS_TOL, T_NORMAL_TOL, T_VERTEX_TOL, T_NORMAL_WEIGHT,
 T_ERROR_WEIGHT, T_ENERGY_WEIGHT, T_TIME_WEIGHT, T_SUCCESS_BONUS, T_TEMPERATURE_SCALE) = range(len(TASK_NAMES))
GOAL_TIP_POSE, GOAL_TIP_POSITION, GOAL_VERTICES = 0.0, 1.0, 2.0  # the values of task[T_GOAL]
# columns of ``errors``: the info's error terms in the order of ``_errors_batch`` (flags as 0 / 1)
ERROR_NAMES = ("tip_error_mm", "normal_error_deg", "vertex_rms_error_mm", "vertex_max_error_mm", "error_mm",
               "within_tolerance", "shape_frozen", "is_success")
TERM_NAMES = ("reward_error", "reward_energy", "reward_time", "reward_success")
_SCALE_MM = 60.0  # lattice_shape._SCALE_MM
_N_VERTICES = 21
_TIP = 3  # the tip frame's index among the four frames


@numba.njit(cache=True, error_model="numpy")
def _score_row(e, task, temperature, melted, axes, command, displacement, tension, bends, vertices, frames,
               target_vertices, target_tip, goal_scaled, heaters, obs_low, obs_high, obs, clipped, errors, terms,
               reward):  # pragma: no cover (compiled)
    # --- errors (``_errors_batch``)
    c = 0.0
    for r in range(3):
        c += frames[e, _TIP, r, 2] * target_tip[e, r, 2]
    c = min(max(c, -1.0), 1.0)
    dv2_sum = 0.0
    vmax = 0.0
    for v in range(_N_VERTICES):
        d0 = vertices[e, v, 0] - target_vertices[e, v, 0]
        d1 = vertices[e, v, 1] - target_vertices[e, v, 1]
        d2 = vertices[e, v, 2] - target_vertices[e, v, 2]
        dv2 = d0 * d0 + d1 * d1 + d2 * d2
        dv2_sum += dv2 * (1.0 / _N_VERTICES)
        vmax = max(vmax, dv2)
    t0 = frames[e, _TIP, 0, 3] - target_tip[e, 0, 3]
    t1 = frames[e, _TIP, 1, 3] - target_tip[e, 1, 3]
    t2 = frames[e, _TIP, 2, 3] - target_tip[e, 2, 3]
    tip_error = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
    normal_deg = math.acos(c) * (180.0 / math.pi)
    rms = math.sqrt(dv2_sum)
    vertex_max = math.sqrt(vmax)
    goal = task[T_GOAL]
    if goal == GOAL_VERTICES:
        err = rms
        within = vertex_max <= task[T_VERTEX_TOL]
    elif goal == GOAL_TIP_POSITION:
        err = tip_error
        within = err <= task[T_POS_TOL]
    else:
        err = tip_error + task[T_NORMAL_WEIGHT] * math.radians(normal_deg)
        within = tip_error <= task[T_POS_TOL] and normal_deg <= task[T_NORMAL_TOL]
    frozen = True
    for z in range(6):
        frozen = frozen and not melted[e, z]
    success = within and frozen
    errors[e, 0], errors[e, 1], errors[e, 2], errors[e, 3], errors[e, 4] = tip_error, normal_deg, rms, vertex_max, err
    errors[e, 5] = 1.0 if within else 0.0
    errors[e, 6] = 1.0 if frozen else 0.0
    errors[e, 7] = 1.0 if success else 0.0
    # --- reward (``_reward_terms``, ``_reward_sum``)
    on = 0.0
    for z in range(6):
        on += heaters[e, z] * (1.0 / 6.0)
    terms[e, 0] = -task[T_ERROR_WEIGHT] * err
    terms[e, 1] = -task[T_ENERGY_WEIGHT] * on
    terms[e, 2] = -task[T_TIME_WEIGHT]
    terms[e, 3] = task[T_SUCCESS_BONUS] if success else 0.0
    reward[e] = terms[e, 0] + terms[e, 1] + terms[e, 2] + terms[e, 3]
    # --- observation (``_observe``): each entry as float32, then clipped into its bounds
    o = obs[e]
    for z in range(6):
        o[z] = np.float32(temperature[e, z] * (1.0 / task[T_TEMPERATURE_SCALE]))
        o[6 + z] = np.float32(1.0 if melted[e, z] else 0.0)
    for s in range(3):
        for j in range(3):
            o[12 + 3 * s + j] = np.float32(1.0 if axes[e, s] == j + 1 else 0.0)
    o[21] = np.float32(command[e] / task[T_MAX_TENDON])
    o[22] = np.float32(displacement[e] / task[T_MAX_TENDON])
    o[23] = np.float32(tension[e] / task[T_FMAX])
    for s in range(3):
        o[24 + s] = np.float32(bends[e, s] / math.pi)
    k = 27
    if task[T_OBSERVE_VERTICES] != 0.0:
        inv = np.float32(1.0 / _SCALE_MM)
        for v in range(_N_VERTICES):
            for r in range(3):
                o[k] = np.float32(vertices[e, v, r]) * inv
                k += 1
    else:
        for r in range(3):
            o[k + r] = np.float32(frames[e, _TIP, r, 3] / _SCALE_MM)
            o[k + 3 + r] = np.float32(frames[e, _TIP, r, 2])
        k += 6
    for j in range(goal_scaled.shape[1]):
        o[k + j] = np.float32(goal_scaled[e, j])
    out = False
    for j in range(o.shape[0]):
        if o[j] < obs_low[j]:
            o[j] = obs_low[j]
            out = True
        elif o[j] > obs_high[j]:
            o[j] = obs_high[j]
            out = True
    clipped[e] = out


@numba.njit(cache=True, error_model="numpy")
def score_rows(task, temperature, melted, axes, command, displacement, tension, bends, vertices, frames,
               target_vertices, target_tip, goal_scaled, heaters, obs_low, obs_high, obs, clipped, errors, terms,
               reward):  # pragma: no cover (compiled)
    """Observation (B, n) float32, ``clipped`` (B,), the error terms (B, 8) in the columns of
    ``ERROR_NAMES``, the reward terms (B, 4) and the reward (B,) of every row, in place.
    ``frames`` (B, 4, 4, 4) are the backend's (the tip is frame 3), ``target_tip`` (B, 4, 4)."""
    for e in range(temperature.shape[0]):
        _score_row(e, task, temperature, melted, axes, command, displacement, tension, bends, vertices, frames,
                   target_vertices, target_tip, goal_scaled, heaters, obs_low, obs_high, obs, clipped, errors,
                   terms, reward)


@numba.njit(cache=True, error_model="numpy", parallel=True)
def score_rows_threaded(n_chunks, task, temperature, melted, axes, command, displacement, tension, bends, vertices,
                        frames, target_vertices, target_tip, goal_scaled, heaters, obs_low, obs_high, obs, clipped,
                        errors, terms, reward):  # pragma: no cover (compiled)
    """:func:`score_rows` in ``n_chunks`` chunks of rows on numba's threads (``prange``)."""
    n = temperature.shape[0]
    size = (n + n_chunks - 1) // n_chunks
    for c in numba.prange(n_chunks):
        for e in range(c * size, min(n, (c + 1) * size)):
            _score_row(e, task, temperature, melted, axes, command, displacement, tension, bends, vertices, frames,
                       target_vertices, target_tip, goal_scaled, heaters, obs_low, obs_high, obs, clipped, errors,
                       terms, reward)
