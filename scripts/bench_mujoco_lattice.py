"""Cross-validation and speed of the MuJoCo lattice against the analytic model (issue 11, L).

Sections 1-3 and 5 for each tendon routing (``--routings``: ``eyelets``, a spatial tendon over the
eyelet sites, and ``channel``, a fixed tendon with the constant moment arm h ω_x per crease).

1. The three cases of the paper's Fig. 1 — (a) ω_1,3 ω_2,3 ω_3,3, (b) ω_1,1 ω_2,1 ω_3,1,
   (c) ω_1,2 and ω_3,1 — melted at once from the flat sheet and pulled by 1-4 mm of tendon
   (displacement mode) and by 0.5-2 N (tension mode): MuJoCo to rest vs
   :func:`~cj_envs.models.fm_lattice.solve_displacement` / ``solve_tension``; largest vertex
   and tip differences (mm and % of the lattice's length 6a = 60 mm).
2. ``--samples`` random axis selections (each segment solid or one of its three axes, not all
   solid), half in displacement mode (0-5 mm) and half in tension mode (0-5 N): median, p95 and
   max of the tip and largest-vertex differences (% of length), the worst case named.
3. Successive melting: the paper's experiment (melt ω_1,3 ω_2,3 ω_3,3 together, or one segment
   at a time, the tendon held at 2 mm) through the envs' full step (heaters → phase → locks →
   statics) on both backends: final vertices.
4. The error against the settle tolerance (the MuJoCo lattice has no discretisation to vary: a
   hinge per axis is exact kinematics, so the settle is what trades accuracy for speed).
5. Speed: LatticeShape-v0 steps/s on both backends next to Gymnasium's Reacher-v5 in the same
   run (cj_envs.bench.measure_single: median of windows).

    MUJOCO_GL=egl .venv/bin/python scripts/bench_mujoco_lattice.py [--samples 200] [--routings eyelets channel]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import cj_envs  # noqa: F401 - registers the envs
from cj_envs.backends.lattice import AnalyticLatticeBackend
from cj_envs.backends.mujoco_lattice import MujocoLatticeBackend
from cj_envs.models import fm_lattice as fl

FIG1 = {"(a) w13 w23 w33": (3, 3, 3), "(b) w11 w21 w31": (1, 1, 1), "(c) w12, w31": (2, 0, 1)}


def compare(be: MujocoLatticeBackend, params: fl.LatticeParams, axes, command: float) -> dict[str, float]:
    t0 = time.perf_counter()
    be.equilibrium(axes, command)
    ms = 1e3 * (time.perf_counter() - t0)
    solve = fl.solve_displacement if be.mode == "displacement" else fl.solve_tension
    st = solve(axes, command, params)
    shape = fl.lattice_shape(axes, st.angles, params)
    dv = np.linalg.norm(be.vertex_positions() - shape.vertices, axis=1)
    dtip = np.linalg.norm(be.tip_frame()[:3, 3] - shape.tip[:3, 3])
    return {"vertex_mm": dv.max(), "tip_mm": dtip, "tension_mj": be.tendon_tension(), "tension_an": float(st.tension),
            "saturated": be.tendon_saturated(), "steps": be.settle_info()["settle_steps"],
            "settled": be.settle_info()["settled"], "ms": ms}


def tables(p: fl.LatticeParams, args: argparse.Namespace) -> None:
    """Sections 1-3 for one tendon routing."""
    label = f"[{p.tendon_routing}] "
    length = 6 * p.grid_pitch
    be_d = MujocoLatticeBackend(p, mode="displacement")
    be_t = MujocoLatticeBackend(p, mode="tension")

    print(f"## {label}The three Fig. 1 cases of paper 004 (melted at once from flat)\n")
    print("| case | command | tension MuJoCo / analytic (N) | max vertex Δ (mm) | tip Δ (mm) | tip Δ (% L) | "
          "settle steps |")
    print("|---|---|---|---|---|---|---|")
    for name, axes in FIG1.items():
        for be, commands, unit in ((be_d, (1.0, 2.0, 3.0, 4.0), "mm"), (be_t, (0.5, 1.0, 2.0), "N")):
            for cmd in commands:
                r = compare(be, p, axes, cmd)
                sat = " (stall)" if r["saturated"] else ""
                print(f"| {name} | {cmd:g} {unit} | {r['tension_mj']:.3f} / {r['tension_an']:.3f}{sat} | "
                      f"{r['vertex_mm']:.4f} | {r['tip_mm']:.4f} | {100 * r['tip_mm'] / length:.4f} | {r['steps']} |")

    rng = np.random.default_rng(args.seed)
    rows = []
    while len(rows) < args.samples:
        axes = tuple(int(a) for a in rng.integers(0, 4, 3))
        if axes == (0, 0, 0):
            continue
        tension_mode = len(rows) % 2 == 1
        cmd = float(rng.uniform(0.0, 5.0))
        r = compare(be_t if tension_mode else be_d, p, axes, cmd)
        r.update(axes=axes, cmd=cmd, mode="tension" if tension_mode else "displacement")
        rows.append(r)
    tip = np.array([100 * r["tip_mm"] / length for r in rows])
    vert = np.array([100 * r["vertex_mm"] / length for r in rows])
    worst = rows[int(np.argmax(vert))]
    unsettled = sum(not r["settled"] for r in rows)
    print(f"\n## {label}{args.samples} random axis selections, half 0-5 mm (displacement), half 0-5 N (tension)\n")
    print("| quantity | median (% L) | p95 (% L) | max (% L) |")
    print("|---|---|---|---|")
    print(f"| tip | {np.median(tip):.4f} | {np.percentile(tip, 95):.4f} | {tip.max():.4f} |")
    print(f"| largest vertex | {np.median(vert):.4f} | {np.percentile(vert, 95):.4f} | {vert.max():.4f} |")
    print(f"\nsettle steps: median {np.median([r['steps'] for r in rows]):.0f}, max "
          f"{max(r['steps'] for r in rows)}; ms per equilibrium: median {np.median([r['ms'] for r in rows]):.1f}; "
          f"unsettled: {unsettled}; stalled (20 N): {sum(r['saturated'] for r in rows)}")
    print(f"worst: axes {worst['axes']}, {worst['mode']} {worst['cmd']:.3f}, "
          f"tension MuJoCo {worst['tension_mj']:.3f} N vs analytic {worst['tension_an']:.3f} N, "
          f"largest vertex Δ {worst['vertex_mm']:.4f} mm")
    big = [r for r in rows if r["vertex_mm"] > 0.05]
    if big:
        hard = sum(r["saturated"] or r["tension_mj"] > 5 for r in big)
        print(f"vertex Δ > 0.05 mm in {len(big)} cases, of which {hard} at tensions above 5 N or stalled")

    print(f"\n## {label}Successive melting through the full step (heaters → phase → locks → statics), tendon at 2 mm\n")
    print("| sequence | max vertex Δ (mm) | tip bend MuJoCo / analytic (deg) |")
    print("|---|---|---|")
    dt = 1.0
    for name, schedule in (("all at once", [[1, 1, 1, 1, 1, 1]] * 12 + [[0] * 6] * 30),
                           ("one at a time", [[1, 1, 0, 0, 0, 0]] * 12 + [[0] * 6] * 30 + [[0, 0, 1, 1, 0, 0]] * 12
                            + [[0] * 6] * 30 + [[0, 0, 0, 0, 1, 1]] * 12 + [[0] * 6] * 30)):
        mj = MujocoLatticeBackend(p, dt=dt)
        an = AnalyticLatticeBackend(p, dt=dt)
        for u in schedule:
            c = np.array(u + [2.0], dtype=float)
            mj.step(c)
            an.step(c)
        dv = np.linalg.norm(mj.vertex_positions() - an.vertex_positions(), axis=1).max()

        def bend(frame):
            return np.degrees(np.arccos(np.clip(frame[2, 2], -1, 1)))

        print(f"| {name} | {dv:.4f} | {bend(mj.tip_frame()):.2f} / {bend(an.tip_frame()):.2f} |")



def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--routings", nargs="+", default=list(fl.TENDON_ROUTINGS), choices=fl.TENDON_ROUTINGS,
                    help="tendon routings of sections 1-3 and of the speed table")
    ap.add_argument("--speed-seconds", type=float, default=1.0, help="window of each rate measure (s)")
    args = ap.parse_args()
    for routing in args.routings:
        tables(fl.LatticeParams(tendon_routing=routing), args)
        print()
    p = fl.LatticeParams()
    print("\n## Error against the settle tolerance (the Fig. 1 cases at 1-4 mm)\n")
    print("| settle_tol (rad) | max vertex Δ (mm) | mean settle steps | ms per equilibrium |")
    print("|---|---|---|---|")
    for tol in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8):
        be = MujocoLatticeBackend(p, settle_tol=tol)
        res = [compare(be, p, axes, d) for axes in FIG1.values() for d in (1.0, 2.0, 3.0, 4.0)]
        print(f"| {tol:g} | {max(r['vertex_mm'] for r in res):.4f} | {np.mean([r['steps'] for r in res]):.0f} | "
              f"{np.mean([r['ms'] for r in res]):.1f} |")

    from cj_envs.bench import measure_single

    print("\n## Speed (steps/s, median of 3 windows; Reacher-v5 in the same run)\n")
    reacher = measure_single("Reacher-v5", seconds=args.speed_seconds)
    print("| env [backend] | steps/s | × Reacher-v5 |")
    print("|---|---|---|")
    print(f"| Reacher-v5 | {reacher:.0f} | 1 |")
    for routing in args.routings:
        params = fl.LatticeParams(tendon_routing=routing)
        for env_id in ("cj_envs/LatticeShape-v0", "cj_envs/LatticeShapeDiscrete-v0"):
            for backend in ("analytic", "mujoco"):
                rate = measure_single(env_id, seconds=args.speed_seconds, backend=backend, params=params)
                print(f"| {env_id} [{backend}, {routing}] | {rate:.0f} | {rate / reacher:.4f} |")


if __name__ == "__main__":
    main()
