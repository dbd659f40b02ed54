"""Cross-validation and speed of the MuJoCo helical joint and series against the analytic models (issue 11, H).

For ``--samples`` random static actuations within the env's limits (|F_x|, |F_y| ≤ 30 N, TC4),
MuJoCo is run to rest from the straight joint and compared with eqs. (16)-(20): tip position
difference (mm and % of l_0) and bending-angle difference (deg), per number of links, with the
MuJoCo cost (settle steps, ms per equilibrium). Then the env's steps/s on the mujoco backend
(random actions) next to Gymnasium's Reacher-v5 in the same run, and set_params by fields vs by
rebuild. The same for the two-joint series of Fig. 16 (18Ni300-HT + TC4, ``cj_envs/HelicalReach2-v0``'s
physics) against :func:`~cj_envs.models.helical_joint.series_statics`, per number of links per joint.

    MUJOCO_GL=egl .venv/bin/python scripts/bench_mujoco_helical.py [--samples 200] [--links 5 10 20 40] \\
        [--series-links 5 10 20]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
from _interleaved_rates import interleaved_rates, print_rates  # scripts/, beside this file

import cj_envs  # noqa: F401 - registers the envs
from cj_envs.backends import make_backend
from cj_envs.models import helical_joint as hj


def cross_validate(params: hj.HelicalJointParams, forces: np.ndarray, n_links: int) -> dict[str, float]:
    be = make_backend("helical", "mujoco", params, n_links=n_links)
    batch = be.batch
    tips, thetas, steps = [], [], []
    t0 = time.perf_counter()
    for f in forces:
        batch.reset(np.array([0]), forces=f[None])
        tips.append(be.tip_position())
        thetas.append(be.bending_angles()[0])
        steps.append(be.settle_info()["settle_steps"])
    elapsed = time.perf_counter() - t0
    an = hj.joint_statics(forces, params)
    d_tip = np.linalg.norm(np.array(tips) - an.tip_position, axis=1)
    d_theta = np.degrees(np.abs(np.array(thetas) - an.theta))
    pct = 100.0 * d_tip / params.l_0
    worst = int(np.argmax(d_tip))
    return {"links": n_links, "median_mm": np.median(d_tip), "p95_mm": np.percentile(d_tip, 95),
            "median_pct": np.median(pct), "p95_pct": np.percentile(pct, 95), "max_pct": pct.max(),
            "theta_median_deg": np.median(d_theta), "theta_p95_deg": np.percentile(d_theta, 95),
            "settle_steps": np.mean(steps), "ms": 1e3 * elapsed / len(forces),
            "worst_force": forces[worst], "worst_theta_deg": np.degrees(an.theta[worst])}


def cross_validate_series(params: hj.HelicalSeriesParams, forces: np.ndarray, n_links: int) -> dict[str, float]:
    """The two-joint series: MuJoCo from straight vs :func:`~cj_envs.models.helical_joint.series_statics`."""
    be = make_backend("helical_series", "mujoco", params, n_links=n_links)
    batch = be.batch
    tips, thetas, steps = [], [], []
    t0 = time.perf_counter()
    for f in forces:
        batch.reset(np.array([0]), forces=f[None])
        tips.append(be.tip_position())
        thetas.append(be.bending_angles())
        steps.append(be.settle_info()["settle_steps"])
    elapsed = time.perf_counter() - t0
    an = hj.series_statics(forces, params)
    length = params.proximal.l_0 + params.spacer_length + params.distal.l_0
    d_tip = np.linalg.norm(np.array(tips) - an.tip_position, axis=1)
    d_theta = np.degrees(np.abs(np.array(thetas) - an.theta))  # (N, 2)
    pct = 100.0 * d_tip / length
    worst = int(np.argmax(d_tip))
    return {"links": n_links, "median_mm": np.median(d_tip), "p95_mm": np.percentile(d_tip, 95),
            "median_pct": np.median(pct), "p95_pct": np.percentile(pct, 95), "max_pct": pct.max(),
            "theta_p95_deg": np.percentile(d_theta, 95, axis=0), "settle_steps": np.mean(steps),
            "ms": 1e3 * elapsed / len(forces), "worst_force": forces[worst],
            "worst_theta_deg": np.degrees(an.theta[worst])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--links", type=int, nargs="+", default=[5, 10, 20, 40])
    ap.add_argument("--series-links", type=int, nargs="+", default=[5, 10, 20], help="links per joint of the series")
    ap.add_argument("--material", default="TC4")
    ap.add_argument("--max-force", type=float, default=30.0)
    ap.add_argument("--seconds", type=float, default=0.5, help="per env and round of the speed tables")
    ap.add_argument("--rounds", type=int, default=7, help="interleaved rounds of the speed tables")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    params = hj.HelicalJointParams.from_material(args.material)
    rng = np.random.default_rng(args.seed)
    forces = rng.uniform(-args.max_force, args.max_force, size=(args.samples, 2))
    theta = np.degrees(hj.joint_statics(forces, params).theta)
    print(f"## Cross-validation: {args.samples} random actuations, |F_x|, |F_y| <= {args.max_force} N, "
          f"{args.material}, l_0 = {params.l_0} mm (bends {theta.min():.1f}-{theta.max():.1f} deg)\n")
    print("| links | tip median mm | tip p95 mm | median % l_0 | p95 % l_0 | max % l_0 | θ median deg | "
          "θ p95 deg | settle steps | ms / equilibrium |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for n in args.links:
        r = cross_validate(params, forces, n)
        rows.append(r)
        print(f"| {n} | {r['median_mm']:.3f} | {r['p95_mm']:.3f} | {r['median_pct']:.2f} | {r['p95_pct']:.2f} | "
              f"{r['max_pct']:.2f} | {r['theta_median_deg']:.2f} | {r['theta_p95_deg']:.2f} | "
              f"{r['settle_steps']:.1f} | {r['ms']:.2f} |", flush=True)
    for r in rows:
        print(f"worst at {r['links']} links: forces {np.round(r['worst_force'], 1)} N, "
              f"θ {r['worst_theta_deg']:.1f} deg")

    print(f"\n## Speed: env steps/s (random actions, {args.rounds} interleaved rounds of {args.seconds:g} s "
          "windows), same run\n")
    env_id = "cj_envs/HelicalReach-v0"
    specs = [("Reacher-v5", "Reacher-v5", {}), ("HelicalReach-v0 analytic", env_id, {})]
    for n in args.links:
        specs.append((f"HelicalReach-v0 mujoco, {n} links", env_id,
                      {"backend": "mujoco", "backend_kwargs": {"n_links": n}}))
        if n == 20:  # the cables as MuJoCo tendons (before tendons=False), same run
            specs.append((f"HelicalReach-v0 mujoco, {n} links, tendons=True", env_id,
                          {"backend": "mujoco", "backend_kwargs": {"n_links": n, "tendons": True}}))
    print_rates(interleaved_rates(specs, seconds=args.seconds, rounds=args.rounds))

    series = hj.HelicalSeriesParams()
    # within the env's limits: every tension ≤ max_force and both joints elastic (the env ends an
    # episode when a joint yields), by rejection
    draws = rng.uniform(-args.max_force, args.max_force, size=(40 * args.samples, 4))
    f_series = draws[np.all(hj.series_statics(draws, series).yield_ratio <= 1.0, axis=1)][:args.samples]
    th = np.degrees(hj.series_statics(f_series, series).theta)
    length = series.proximal.l_0 + series.spacer_length + series.distal.l_0
    print(f"\n## Two-joint series (HelicalReach2-v0's physics): {args.samples} random actuations, all four "
          f"|F| <= {args.max_force} N and both joints elastic, {series.proximal.material} + "
          f"{series.distal.material}, length {length:.1f} mm "
          f"(proximal bends {th[:, 0].min():.1f}-{th[:, 0].max():.1f} deg, distal {th[:, 1].min():.1f}-"
          f"{th[:, 1].max():.1f} deg)\n")
    print("| links per joint | tip median mm | tip p95 mm | median % | p95 % | max % | θ₁ p95 deg | θ₂ p95 deg | "
          "settle steps | ms / equilibrium |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    srows = []
    for n in args.series_links:
        r = cross_validate_series(series, f_series, n)
        srows.append(r)
        print(f"| {n} | {r['median_mm']:.3f} | {r['p95_mm']:.3f} | {r['median_pct']:.2f} | {r['p95_pct']:.2f} | "
              f"{r['max_pct']:.2f} | {r['theta_p95_deg'][0]:.2f} | {r['theta_p95_deg'][1]:.2f} | "
              f"{r['settle_steps']:.1f} | {r['ms']:.2f} |", flush=True)
    for r in srows:
        print(f"worst at {r['links']} links: forces {np.round(r['worst_force'], 1)} N, "
              f"θ {np.round(r['worst_theta_deg'], 1)} deg")
    print()
    env_id = "cj_envs/HelicalReach2-v0"
    specs = [("Reacher-v5", "Reacher-v5", {}), ("HelicalReach2-v0 analytic", env_id, {})]
    for n in args.series_links:
        specs.append((f"HelicalReach2-v0 mujoco, {n} links per joint", env_id,
                      {"backend": "mujoco", "backend_kwargs": {"n_links": n}}))
        if n == 10:
            specs.append((f"HelicalReach2-v0 mujoco, {n} links per joint, tendons=True", env_id,
                          {"backend": "mujoco", "backend_kwargs": {"n_links": n, "tendons": True}}))
    print_rates(interleaved_rates(specs, seconds=args.seconds, rounds=args.rounds))

    print("\n## set_params: model fields vs rebuild (20 links)\n")
    be = make_backend("helical", "mujoco", params, n_links=20)
    other = params.with_material("18Ni300")
    longer = dataclasses.replace(params, l_0=params.l_0 * 1.1)
    for label, p_new in (("material (fields)", other), ("geometry (rebuild)", longer)):
        t0 = time.perf_counter()
        for k in range(20):
            be.set_params(p_new if k % 2 == 0 else params)
        print(f"{label}: {1e3 * (time.perf_counter() - t0) / 20:.2f} ms per set_params (incl. the re-settle)")


if __name__ == "__main__":
    main()
