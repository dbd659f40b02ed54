"""Cross-validation and speed of the MuJoCo wrist against the analytic model (issue 11, W).

1. Statics, eq. (5): for ``--samples`` random joint positions q (δ uniform in (−π, π],
   θ uniform in [0, 0.95 θ_max]) the chain is started at the uniform bend q, held by the analytic
   wire forces K(q) and run to rest (no friction, no pneumatics); then MuJoCo's rest pose q_mj is
   compared with q (bending-vector difference, deg; tip difference, % of L) and the forces that
   hold MuJoCo there (K(q)) with the analytic K(q_mj) (|ΔF| / |K|, %), per number of links.
2. Dynamics: the same valve commands (random, held 0.1 s, ``--seconds`` s) on both backends from
   the same start; RMS and max difference of the bending vector (deg) and of the wire positions
   (mm), per number of links and MuJoCo step (``--timesteps``), with the drive's friction and
   without it (D = 0: the stick-slip decisions then do not amplify the differences).
3. Speed: WristSuture-v0 and WristSutureForce-v0 steps/s on the mujoco backend (per links and
   MuJoCo step, :data:`SPEED_CONFIGS`) next to Gymnasium's Reacher-v5 in the same run
   (cj_envs.bench.measure_single: median of windows; Reacher measured again at the end).

    MUJOCO_GL=egl .venv/bin/python scripts/bench_mujoco_wrist.py [--samples 200] [--links 4 6 10 20] \\
        [--timesteps 1e-3 5e-3 1e-2]
    MUJOCO_GL=egl .venv/bin/python scripts/bench_mujoco_wrist.py --profile   # where a step's time goes
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

import cj_envs  # noqa: F401 - registers the envs
from cj_envs.backends.mujoco_wrist import MujocoWristBackend
from cj_envs.backends.wrist import AnalyticWristBackend
from cj_envs.models import pneumatic_wrist as pw

#: (links, MuJoCo step s) of the speed table: the default first
SPEED_CONFIGS = ((6, 5e-3), (6, 1e-3), (6, 10e-3), (4, 10e-3), (3, 10e-3))


def statics(params: pw.WristParams, qs: np.ndarray, n_links: int) -> dict[str, float]:
    be = MujocoWristBackend(params, n_links=n_links)
    db, dtip, dforce, steps, unsettled = [], [], [], [], 0
    t0 = time.perf_counter()
    for q in qs:
        force = pw.elastic_force(q, params)
        res = be.equilibrium(force, q0=q)
        unsettled += not res["settled"]
        steps.append(res["steps"])
        q_mj = res["q"]
        db.append(np.degrees(np.linalg.norm(pw.bending_vector(q_mj) - pw.bending_vector(q))))
        k_mj = pw.elastic_force(q_mj, params)
        dforce.append(100.0 * np.linalg.norm(k_mj - force) / max(np.linalg.norm(force), 1e-12))
        from cj_envs.rendering import constant_curvature_arc

        arc_tip = constant_curvature_arc(params.L, float(q[1]), float(q[0]))[-1]
        dtip.append(100.0 * np.linalg.norm(be.tip_position() - arc_tip) / params.L)
    ms = 1e3 * (time.perf_counter() - t0) / len(qs)
    db, dtip, dforce = np.array(db), np.array(dtip), np.array(dforce)
    return {"links": n_links, "db_med": np.median(db), "db_p95": np.percentile(db, 95),
            "tip_med": np.median(dtip), "tip_p95": np.percentile(dtip, 95), "tip_max": dtip.max(),
            "f_med": np.median(dforce), "f_p95": np.percentile(dforce, 95), "f_max": dforce.max(),
            "steps": np.mean(steps), "ms": ms, "unsettled": unsettled}


def dynamics(params: pw.WristParams, n_links: int, seconds: float, seed: int,
             mj_timestep: float | None = None) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    mj = MujocoWristBackend(params, n_links=n_links, mj_timestep=mj_timestep)
    an = AnalyticWristBackend(params, engine="numpy")
    q0 = np.array([0.3, 0.6])
    mj.reset(q=q0)
    an.reset(q=q0)
    db, dx = [], []
    cmd = np.zeros(4)
    t0 = time.perf_counter()
    for k in range(int(round(seconds / an.control_dt))):
        if k % 5 == 0:
            cmd = rng.uniform(-1.0, 1.0, 4)
        mj.step(cmd)
        an.step(cmd)
        db.append(np.degrees(np.linalg.norm(mj.bending_vector() - an.bending_vector())))
        dx.append(np.max(np.abs(mj.wire_positions() - an.wire_positions())))
    db, dx = np.array(db), np.array(dx)
    return {"links": n_links, "h": mj.mj_timestep, "rms_deg": float(np.sqrt(np.mean(db**2))), "max_deg": db.max(),
            "x_rms_mm": float(np.sqrt(np.mean(dx**2))), "x_max_mm": dx.max(),
            "ms_per_step": 1e3 * (time.perf_counter() - t0) / len(db)}


def profile(env_id: str, steps: int, **make_kwargs) -> dict[str, float]:
    """Where an env step's time goes (µs per step, after a warm-up): the whole ``env.step``, the
    backend's ``step`` inside it, and MuJoCo's ``mj_step`` calls inside that (timed one by one)."""
    import gymnasium as gym
    import mujoco

    env = gym.make(env_id, **make_kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(steps)]
    be = env.unwrapped.backend
    t_mj: list[float] = []
    t_be: list[float] = []
    real_step, real_be_step = mujoco.mj_step, be.step

    def timed_mj(m, d):
        t0 = time.perf_counter()
        real_step(m, d)
        t_mj.append(time.perf_counter() - t0)

    def timed_be(*a, **k):
        t0 = time.perf_counter()
        real_be_step(*a, **k)
        t_be.append(time.perf_counter() - t0)

    try:
        mujoco.mj_step, be.step = timed_mj, timed_be
        out = {}
        for _ in range(2):  # the first pass loads the compiled kernels
            t_mj.clear()
            t_be.clear()
            t0 = time.perf_counter()
            for a in actions:
                _, _, term, trunc, _ = env.step(a)
                if term or trunc:
                    env.reset()
            total = time.perf_counter() - t0
            out = {"env_us": 1e6 * total / steps, "backend_us": 1e6 * sum(t_be) / steps,
                   "mj_us": 1e6 * sum(t_mj) / steps, "mj_per_step": len(t_mj) / steps,
                   "mj_each_us": 1e6 * sum(t_mj) / max(len(t_mj), 1)}
    finally:
        mujoco.mj_step = real_step
        env.close()
    return out


def reacher_step_us(steps: int) -> float:
    import gymnasium as gym

    env = gym.make("Reacher-v5")
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(steps)]
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return 1e6 * (time.perf_counter() - t0) / steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--links", type=int, nargs="+", default=[4, 6, 10, 20])
    ap.add_argument("--seconds", type=float, default=4.0, help="length of the dynamic comparison (s)")
    ap.add_argument("--speed-seconds", type=float, default=1.0, help="window of each rate measure (s)")
    ap.add_argument("--timesteps", type=float, nargs="+", default=[1e-3, 5e-3, 10e-3],
                    help="MuJoCo steps (s) of the dynamic comparison")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--profile", action="store_true",
                    help="only the split of an env step's time (env, backend, mj_step) next to Reacher-v5's step")
    args = ap.parse_args()
    if args.profile:
        print("| env [backend_kwargs] | env.step (µs) | backend.step (µs) | mj_step (µs) | mj_steps per step | "
              "µs per mj_step | Reacher-v5 env.step (µs) |")
        print("|---|---|---|---|---|---|---|")
        for env_id in ("cj_envs/WristSuture-v0", "cj_envs/WristSutureForce-v0"):
            for kw in ({}, {"mj_timestep": 1e-3}, {"engine": "numpy"}):
                reacher = reacher_step_us(2000)
                r = profile(env_id, 400, backend="mujoco", backend_kwargs=kw)
                print(f"| {env_id} {kw or '(defaults)'} | {r['env_us']:.0f} | {r['backend_us']:.0f} | "
                      f"{r['mj_us']:.0f} | "
                      f"{r['mj_per_step']:.0f} | {r['mj_each_us']:.1f} | {reacher:.0f} |")
        return
    p = pw.WristParams()
    rng = np.random.default_rng(args.seed)
    qs = np.stack([rng.uniform(-np.pi, np.pi, args.samples), rng.uniform(0.0, 0.95 * p.theta_max, args.samples)],
                  axis=-1)

    print(f"## Statics: MuJoCo's rest pose under K(q) vs q, {args.samples} poses (theta up to 0.95 theta_max)\n")
    print("| links | Δb median (deg) | Δb p95 (deg) | tip median (% L) | tip p95 (% L) | tip max (% L) | "
          "|K(q_mj) − K(q)|/|K| median (%) | p95 (%) | max (%) | settle steps | ms/pose | unsettled |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for n in args.links:
        r = statics(p, qs, n)
        print(f"| {n} | {r['db_med']:.3f} | {r['db_p95']:.3f} | {r['tip_med']:.3f} | {r['tip_p95']:.3f} | "
              f"{r['tip_max']:.3f} | {r['f_med']:.2f} | {r['f_p95']:.2f} | {r['f_max']:.2f} | {r['steps']:.0f} | "
              f"{r['ms']:.1f} | {r['unsettled']} |")

    frictionless = dataclasses.replace(p, D=0.0)
    for label, params in (("", p), (" — without the drive's friction (D = 0)", frictionless)):
        print(f"\n## Dynamics{label}: the same random valve commands (held 0.1 s) for {args.seconds:g} s from "
              "q = (0.3, 0.6)\n")
        print("| links | MuJoCo step (ms) | Δb RMS (deg) | Δb max (deg) | ΔX RMS (mm) | ΔX max (mm) | "
              "ms per control step |")
        print("|---|---|---|---|---|---|---|")
        for n in args.links:
            for h in args.timesteps:
                r = dynamics(params, n, args.seconds, args.seed, h)
                print(f"| {n} | {1e3 * r['h']:g} | {r['rms_deg']:.2f} | {r['max_deg']:.2f} | {r['x_rms_mm']:.3f} | "
                      f"{r['x_max_mm']:.3f} | {r['ms_per_step']:.2f} |")

    from cj_envs.bench import measure_single

    print("\n## Speed (steps/s, median of 3 windows; Reacher-v5 in the same run)\n")
    reacher = measure_single("Reacher-v5", seconds=args.speed_seconds)
    print("| env [backend] | links | MuJoCo step (ms) | steps/s | × Reacher-v5 |")
    print("|---|---|---|---|---|")
    print(f"| Reacher-v5 | | | {reacher:.0f} | 1 |")
    for env_id in ("cj_envs/WristSuture-v0", "cj_envs/WristSutureForce-v0"):
        rate = measure_single(env_id, seconds=args.speed_seconds, backend="analytic")
        print(f"| {env_id} [analytic] | | | {rate:.0f} | {rate / reacher:.3f} |")
        for n, h in SPEED_CONFIGS:
            rate = measure_single(env_id, seconds=args.speed_seconds, backend="mujoco",
                                  backend_kwargs={"n_links": n, "mj_timestep": h})
            print(f"| {env_id} [mujoco] | {n} | {1e3 * h:g} | {rate:.0f} | {rate / reacher:.3f} |")
    reacher2 = measure_single("Reacher-v5", seconds=args.speed_seconds)
    print(f"| Reacher-v5 (again, after) | | | {reacher2:.0f} | {reacher2 / reacher:.3f} |")


if __name__ == "__main__":
    main()
