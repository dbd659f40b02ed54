"""Cross-validation and speed of the MuJoCo notched tube against the analytic model (issue 11, N).

Three comparisons of MuJoCo run to rest with :func:`~cj_envs.models.notched_tube.solve_statics`
(the CEIS chain with eq. 8's friction, hysteretic branch), default params, gravity on (the
tube's weight, along −y), per number of hinges per beam:

* ``--samples`` random static actuations from rest (the env's command u uniform in [−1, 1]²,
  pulls up to 14.7 N: the deforming branch);
* the same number after a random history (pulled to one random command, then another: each
  wire's friction memory in play, loading or unloading);
* the paper's hysteresis loop (0 → 1.5 kg → 0 on the +x wire, §4.2): tip differences along it
  and the enclosed areas.

Tip difference in mm and in % of the notched part's length (72 mm from the base tube's end to
the tip), median / p95 / max, with the MuJoCo cost (settle steps, ms per equilibrium). Then
the env's steps/s on the mujoco backend next to Gymnasium's Reacher-v5 (and the analytic
backend) in the same run.

    MUJOCO_GL=egl .venv/bin/python scripts/bench_mujoco_notched_tube.py [--samples 200] [--links 1 2 4 8]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _interleaved_rates import interleaved_rates, print_rates  # scripts/, beside this file

import cj_envs  # noqa: F401 - registers the envs
from cj_envs.backends.mujoco_notched_tube import MujocoNotchedTubeBackend
from cj_envs.envs.notched_tube_reach import NotchedTubeReachEnv
from cj_envs.models.notched_tube import NotchedTubeParams, hysteresis_loop, solve_statics


def _stats(d_tip: np.ndarray, length: float) -> dict[str, float]:
    pct = 100.0 * d_tip / length
    return {"median_mm": float(np.median(d_tip)), "p95_mm": float(np.percentile(d_tip, 95)),
            "median_pct": float(np.median(pct)), "p95_pct": float(np.percentile(pct, 95)), "max_pct": float(pct.max())}


def cross_validate(params: NotchedTubeParams, histories: list[list[np.ndarray]], links: int) -> dict[str, float]:
    """Each history's last tip, MuJoCo vs analytic (each history applied from rest, in order)."""
    be = MujocoNotchedTubeBackend(params, links_per_beam=links)
    tips, an_tips, steps, failed = [], [], [], 0
    elapsed, n_eq = 0.0, 0
    for history in histories:
        be.reset()
        for pulls in history:
            t0 = time.perf_counter()
            be.step(pulls)
            elapsed += time.perf_counter() - t0
            steps.append(be.settle_info()["settle_steps"])
            failed += not be.converged()
            n_eq += 1
        tips.append(be.tip_position())
    for history in histories:
        state = None
        for pulls in history:
            state = solve_statics(pulls, params, state, tol=1e-10)
        an_tips.append(state.tip_position)
    d_tip = np.linalg.norm(np.array(tips) - np.array(an_tips), axis=1)
    out = _stats(d_tip, params.tube_length - params.base_length)
    out.update(links=links, settle_steps=float(np.mean(steps)), ms=1e3 * elapsed / n_eq, failed=failed,
               worst=int(np.argmax(d_tip)))
    return out


def loop_table(params: NotchedTubeParams, links: int) -> dict[str, float]:
    loop = hysteresis_loop(params)
    be = MujocoNotchedTubeBackend(params, links_per_beam=links)
    tips = []
    for tension in loop.pulls:
        command = np.zeros(params.n_wires)
        command[0] = tension
        be.step(command)
        tips.append(be.tip_position())
    tips = np.array(tips)
    d = np.linalg.norm(tips - loop.tip_positions, axis=1)
    up = loop.loading
    half = int(np.argmin(np.abs(loop.masses[up] - 0.75)))  # the two branches at 0.75 kg
    down = np.flatnonzero(~up)[::-1][half]
    mj_loop = type(loop)(loop.masses, loop.pulls, tips, loop.loading, loop.converged)
    return {"links": links, "max_mm": float(d.max()), "median_mm": float(np.median(d)),
            "area_analytic": loop.area(0), "area_mujoco": mj_loop.area(0),
            "gap_analytic": float(loop.tip_positions[down, 0] - loop.tip_positions[half, 0]),
            "gap_mujoco": float(tips[down, 0] - tips[half, 0])}


def speed_table(args: argparse.Namespace) -> None:
    """The env speed table: every row beside Reacher-v5 in interleaved rounds."""
    print(f"\n## Speed: env steps/s (random actions, {args.rounds} interleaved rounds of {args.seconds:g} s "
          "windows), same run\n")
    tube = "cj_envs/NotchedTubeReach-v0"
    specs = [("Reacher-v5", "Reacher-v5", {}), ("NotchedTubeReach-v0 analytic (engine auto)", tube, {})]
    for links in args.links:
        specs.append((f"NotchedTubeReach-v0 mujoco, {links} links per beam", tube,
                      {"backend": "mujoco", "backend_kwargs": {"links_per_beam": links}}))
        if links == 2:  # the wires as MuJoCo tendons, as before tendons=False, same run
            specs.append(("NotchedTubeReach-v0 mujoco, 2 links per beam, tendons=True", tube,
                          {"backend": "mujoco", "backend_kwargs": {"links_per_beam": 2, "tendons": True}}))
    for tendons in (False, True):
        specs.append((f"NotchedTubeReach-v0 mujoco, 2 links, dynamic=True, tendons={tendons}", tube,
                      {"backend": "mujoco", "backend_kwargs": {"dynamic": True, "tendons": tendons}}))
    print_rates(interleaved_rates(specs, seconds=args.seconds, rounds=args.rounds))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--links", type=int, nargs="+", default=[1, 2, 4, 8])
    ap.add_argument("--seconds", type=float, default=0.5, help="per env and round of the speed table")
    ap.add_argument("--rounds", type=int, default=7, help="interleaved rounds of the speed table")
    ap.add_argument("--speed-only", action="store_true", help="only the speed table")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if args.speed_only:
        speed_table(args)
        return

    params = NotchedTubeParams()
    env = NotchedTubeReachEnv()  # the env's command → pulls map (max_pull 14.715 N, pretension 0)
    rng = np.random.default_rng(args.seed)
    from_rest = [[env.wire_pulls(rng.uniform(-1, 1, 2))] for _ in range(args.samples)]
    with_history = [[env.wire_pulls(rng.uniform(-1, 1, 2)) for _ in range(3)] for _ in range(args.samples)]
    length = params.tube_length - params.base_length
    header = ("| links per beam | tip median mm | tip p95 mm | median % | p95 % | max % | settle steps | "
              "ms / equilibrium | unsettled |")
    for title, cases in (("from rest (deforming branch)", from_rest),
                         ("after a random history of 2 commands (hysteretic)", with_history)):
        print(f"\n## {args.samples} random actuations {title}; default params, gravity on; % of the "
              f"notched part's {length:.0f} mm\n")
        print(header)
        print("|---|---|---|---|---|---|---|---|---|")
        for links in args.links:
            r = cross_validate(params, cases, links)
            print(f"| {links} | {r['median_mm']:.3f} | {r['p95_mm']:.3f} | {r['median_pct']:.3f} | "
                  f"{r['p95_pct']:.3f} | {r['max_pct']:.3f} | {r['settle_steps']:.1f} | {r['ms']:.2f} | "
                  f"{r['failed']} |", flush=True)

    print("\n## The paper's hysteresis loop: 0 → 1.5 kg → 0 by 0.1 kg on the +x wire\n")
    print("| links per beam | tip diff median mm | max mm | loop area (N·mm) analytic | MuJoCo | "
          "unloading − loading tip x at 0.75 kg, analytic mm | MuJoCo mm |")
    print("|---|---|---|---|---|---|---|")
    for links in args.links:
        r = loop_table(params, links)
        print(f"| {links} | {r['median_mm']:.3f} | {r['max_mm']:.3f} | {r['area_analytic']:.1f} | "
              f"{r['area_mujoco']:.1f} | {r['gap_analytic']:.3f} | {r['gap_mujoco']:.3f} |", flush=True)

    print("\n## set_params (2 links per beam): model fields vs rebuild, each with the re-settle\n")
    be = MujocoNotchedTubeBackend(params)
    be.step(env.wire_pulls(np.array([0.6, -0.3])))
    for label, other in (("modulus E (fields)", NotchedTubeParams(E=54e3)),
                         ("friction mu (the rule's)", NotchedTubeParams(mu=0.25)),
                         ("beam thickness (rebuild)", NotchedTubeParams(beam_thickness=0.48)),
                         ("payload mass (rebuild)", NotchedTubeParams(payload_mass=10.0))):
        t0 = time.perf_counter()
        for k in range(20):
            be.set_params(other if k % 2 == 0 else params)
        print(f"{label}: {1e3 * (time.perf_counter() - t0) / 20:.2f} ms per set_params")

    speed_table(args)

if __name__ == "__main__":
    main()
