"""The MuJoCo wrist's pneumatics between MuJoCo steps (:mod:`cj_envs.backends.mujoco_wrist`).

Plain Python on indexable sequences (lists or 1-D float arrays), so one source serves both of
the backend's engines: ``engine="numpy"`` calls these functions on Python lists (on 4-8 numbers a
float operation costs a tenth of a numpy call); ``engine="numba"`` (``"auto"`` when numba is
installed, the ``fast`` extra) calls them compiled by :func:`compiled` on float arrays. The
formulas are those of :class:`~cj_envs.models.pneumatic_wrist.WristSimulator`'s pneumatic half
step (spool lag, eq. (1)'s forces, ISO 6358 flow with the laminar end and the port clamp, the
polytropic compression), with the constants the backend copies from it.

The multi-rate scheme. MuJoCo steps the chain by ``h = n · dt`` (``n`` internal steps ``dt`` of
the pneumatics). Before a MuJoCo step, :func:`advance` runs the ``n`` pneumatic steps as a
**predictor** from the rods' positions and speeds at the start (positions extrapolated with that
speed) into a scratch state and puts the mean cylinder force over them, minus eq. (5)'s nonlinear
wire term, on the actuators; MuJoCo steps; after it, :func:`advance` reads the rods' new positions
and speeds and runs the ``n`` steps again as the **corrector** from the kept state, the positions
now interpolated between the old and the new ones and the speeds the new ones, into the kept
state, and sets the wires' friction D e^{2μθ} from the new bend. With ``n = 1`` the predictor's
force is the force of the start's pressures and the corrector sees MuJoCo's new state: exactly
the one-rate scheme (force, MuJoCo step, chambers), whatever the predictor did.

Layouts (offsets named ``W_*`` and ``C_*`` below): ``work`` (:data:`WORK_SIZE`,) = the kept
state (chamber pressures P, 8, MPa absolute, upper 1-4 then lower 1-4; spools S, 4; force-loop
integrals, 4, N·s; last force references, 4, N), the predictor's scratch state (20), X (4, mm),
Ẋ (4, mm/s), the predicted end X (4), forces (8, N), the command (4: spool commands, or the
control step's starting force references) and its ramp per internal step (4); ``const``
(:data:`CONST_SIZE`,) = the simulator's constants in the order of :data:`CONSTANTS`, the
chambers' dead-plus-stroke volumes v0 (8, mm³), piston areas (8, mm²), compression factors n·dt·A
(8, mm²·s), the wires' rest lengths (4, m), 4 unused, then (L mm, r mm, E_wI_w N·mm²), (D N, 2μ),
MuJoCo's step h (s), the pneumatic steps per MuJoCo step and the force-mode flag (1.0 or 0.0).
Offsets rather than slices, so that a Python list works as well as an array.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["CONSTANTS", "STATE_SIZE", "WORK_SIZE", "CONST_SIZE", "pneumatic_window", "advance", "compiled"]

#: the entries of the simulator's constants at the start of ``const``, in order
CONSTANTS = ("spool_alpha", "p_feed", "p_atm", "vb", "lam", "inv_1mvb", "lam_slope", "flow_k", "p_floor",
             "kp", "ki", "kff_dt", "integral_cap", "dt", "A_u", "A_l", "offset", "two_mu")
#: length of the pneumatic state
STATE_SIZE = 20
#: offsets into ``work``
W_STATE, W_SCRATCH, W_X, W_XD, W_XEND, W_FORCES, W_CMD, W_RAMP, WORK_SIZE = 0, 20, 40, 44, 48, 52, 60, 64, 68
#: offsets into ``const``
C_GEO, C_WIRE, C_FRICTION, C_H, C_INNER, C_FORCE_MODE, CONST_SIZE = 18, 50, 53, 55, 56, 57, 58


def pneumatic_window(work, const, src, dst, k0, n, force_mode, xs, xe, xv, fo):
    """``n`` internal steps of the valves and chambers from the state at ``work[src:src+20]`` into
    ``work[dst:dst+20]`` (may be the same), the rods at ``xs + (xe − xs)·j/n`` (mm) after step j
    moving at ``xv`` (mm/s) (offsets of 4-vectors in ``work``); ``work[fo:fo+4]`` gets the mean
    cylinder force (N, eq. (1)) over the steps, each from the pressures before that step's
    chamber update. ``k0``: the internal steps of this control step already taken (the force
    references ramp over the control step)."""
    alpha, p_feed, p_atm, vb, lam = const[0], const[1], const[2], const[3], const[4]
    inv_1mvb, lam_slope, flow_k, p_floor = const[5], const[6], const[7], const[8]
    kp, ki, kff_dt, cap, dt = const[9], const[10], const[11], const[12], const[13]
    A_u, A_l, offset = const[14], const[15], const[16]
    if dst != src:
        for i in range(STATE_SIZE):
            work[dst + i] = work[src + i]
    for i in range(4):
        work[fo + i] = 0.0
    for j in range(n):
        for i in range(4):
            f = A_u * work[dst + i] - A_l * work[dst + i + 4] - offset
            if force_mode:  # the inner PI loop with feed-forward of the ramped reference
                ref = work[W_CMD + i] + (k0 + j + 1) * work[W_RAMP + i]
                err = ref - f
                integral = work[dst + 12 + i] + dt * err
                integral = cap if integral > cap else (-cap if integral < -cap else integral)
                work[dst + 12 + i] = integral
                u = kp * err + ki * integral + kff_dt * (ref - work[dst + 16 + i])
                work[dst + 16 + i] = ref
            else:
                u = work[W_CMD + i]
            u = 1.0 if u > 1.0 else (-1.0 if u < -1.0 else u)
            work[dst + 8 + i] += alpha * (u - work[dst + 8 + i])
            work[fo + i] += f
        frac = (j + 1.0) / n
        for c in range(8):
            i = c if c < 4 else c - 4
            sign = 1.0 if c < 4 else -1.0
            x = sign * (work[xs + i] + frac * (work[xe + i] - work[xs + i]))
            v = sign * work[xv + i]
            sp = sign * work[dst + 8 + i]
            pc = work[dst + c]
            inv_v = 1.0 / (const[C_GEO + c] + const[C_GEO + 8 + c] * x)
            port = (p_feed if sp > 0.0 else 0.0) + p_atm
            if pc > port:
                hi, lo = pc, port
            else:
                hi, lo = port, pc
            pr = lo / hi
            z = ((vb if pr < vb else (lam if pr > lam else pr)) - vb) * inv_1mvb
            psi = math.sqrt(1.0 - z * z)
            laminar = lam_slope * (1.0 - pr)
            if laminar < psi:
                psi = laminar
            reach = flow_k * (sp if sp > 0.0 else -sp) * hi * psi * inv_v
            dp = port - pc
            if dp > reach:
                dp = reach
            elif dp < -reach:
                dp = -reach
            pj = pc + dp - const[C_GEO + 16 + c] * v * pc * inv_v
            work[dst + c] = pj if pj > p_floor else p_floor
    for i in range(4):
        work[fo + i] /= n


def advance(work, const, k0, correct, predict, ctrl, ten_length, ten_velocity, frictionloss):
    """Between two MuJoCo steps (see the module docstring). ``correct``: run the corrector of the
    MuJoCo step that ended (its internal steps started at ``k0 − inner``), reading the rods' new
    X, Ẋ (mm, mm/s) from MuJoCo's tendon lengths and speeds (m, m/s), and set the wires'
    ``frictionloss`` D e^{2μθ} (N) at the new bend. ``predict``: run the predictor of the MuJoCo
    step about to start (internal steps from ``k0``) and put its mean cylinder forces minus
    eq. (5)'s nonlinear wire term into ``ctrl`` (N)."""
    n = int(const[C_INNER])
    force_mode = const[C_FORCE_MODE] > 0.5
    L, r, w = const[C_WIRE], const[C_WIRE + 1], const[C_WIRE + 2]
    two_r = 2.0 * r
    if correct:
        for i in range(4):
            work[W_XEND + i] = work[W_X + i]  # the old positions: the corrector's start
            work[W_X + i] = (float(ten_length[i]) - const[C_GEO + 24 + i]) * 1e3
            work[W_XD + i] = float(ten_velocity[i]) * 1e3
        pneumatic_window(work, const, W_STATE, W_STATE, k0 - n, n, force_mode, W_XEND, W_X, W_XD, W_FORCES + 4)
        bx = (work[W_X + 2] - work[W_X]) / two_r
        by = (work[W_X + 3] - work[W_X + 1]) / two_r
        fl = const[C_FRICTION] * math.exp(const[C_FRICTION + 1] * math.sqrt(bx * bx + by * by))
        for i in range(4):
            frictionloss[i] = fl
    if predict:
        h = const[C_H]
        for i in range(4):
            work[W_XEND + i] = work[W_X + i] + h * work[W_XD + i]
        pneumatic_window(work, const, W_STATE, W_SCRATCH, k0, n, force_mode, W_X, W_XEND, W_XD, W_FORCES)
        # eq. (5)'s nonlinear wire term (mirror of cj_envs.models.mjcf.wrist.wire_stiffness_correction)
        bx = (work[W_X + 2] - work[W_X]) / two_r
        by = (work[W_X + 3] - work[W_X + 1]) / two_r
        x1, x2 = -r * bx, -r * by
        l1, l2, l3, l4 = L + x1, L + x2, L - x1, L - x2
        i1, i2, i3, i4 = w / l1, w / l2, w / l3, w / l4
        extra = i1 + i2 + i3 + i4 - 4.0 * w / L
        half_t2_r = 0.5 * (bx * bx + by * by) * r
        gx = (extra * bx - half_t2_r * (i3 / l3 - i1 / l1)) * (0.5 / r)
        gy = (extra * by - half_t2_r * (i4 / l4 - i2 / l2)) * (0.5 / r)
        ctrl[0] = work[W_FORCES] + gx
        ctrl[1] = work[W_FORCES + 1] + gy
        ctrl[2] = work[W_FORCES + 2] - gx
        ctrl[3] = work[W_FORCES + 3] - gy


_COMPILED: Any = None


def compiled() -> Any:
    """:func:`advance` compiled by numba (imported here, on first use; cached on disk). Raises
    ``ImportError`` when numba is missing."""
    global _COMPILED
    if _COMPILED is None:
        import numba
        from numba.extending import register_jitable

        register_jitable(pneumatic_window)  # callable from the compiled advance, still plain Python here
        _COMPILED = numba.njit(cache=True)(advance)
    return _COMPILED
