"""PCC vs Cosserat statics of the hybrid arm (issue 17): how far apart the two models put the
tip, and what the Cosserat solve costs.

Actuations are drawn as the reach envs draw their goals: motor tensions uniform in
[pretension, 50 N] (the reach envs' range; the guide tubes pass 10 → 6.96 N and 50 → 15.22 N
of them to the base, issue 13), wrist pitch uniform in ±90°, roll in ±180°, grip in 0-60°.
Each is solved cold (from straight) by both models, with gravity off and on and with a payload
at the jaw tip (``--payload``, 20 g; the paper loads 1-200 g), and by the Cosserat model with torsion made rigid
(GJ × 1e6: what is left is the PCC discretization, the curvature that varies within a unit).

Tables (Markdown on stdout, ``--md``/``--json`` to files):

1. tip difference PCC vs Cosserat, mm and % of the arm's length (backbone + wrist, 143 mm):
   median, p95, max; the same for rigid torsion; and the backbone's twist;
2. solve time: median ms per cold solve of either model one at a time, per problem of one
   batched call over all actuations, and per step of an env-like warm-started random walk;
   the Cosserat/PCC ratio of each (aim: <= 10). Timings are the minimum over ``--repeats``
   interleaved runs (the machine may be shared).

    python scripts/bench_hybrid_arm_cosserat.py [--n 200] [--seed 0] [--json results/cosserat.json]
    python scripts/bench_hybrid_arm_cosserat.py --quick        # 40 actuations, 1 repeat
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from cj_envs.models import hybrid_arm
from cj_envs.models.hybrid_arm import HybridArmParams, solve_statics, transmitted_tension
from cj_envs.models.hybrid_arm_cosserat import solve_statics_cosserat, torsional_stiffness

MAX_TENSION = 50.0  # N at the motor, the reach envs' max_tension (the paper's largest motor tension)
AIM_RATIO = 10.0


def actuations(params: HybridArmParams, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Base tensions (n, m) N and wrist poses (n, 3) rad, env-like."""
    rng = np.random.default_rng(seed)
    motor = rng.uniform(params.pretension, MAX_TENSION, (n, params.n_shafts))
    wrist = np.stack(
        [
            rng.uniform(-params.pitch_limit, params.pitch_limit, n),
            rng.uniform(-params.roll_limit, params.roll_limit, n),
            rng.uniform(0.0, params.grip_max, n),
        ],
        axis=-1,
    )
    return transmitted_tension(motor, params), wrist


def walk(params: HybridArmParams, steps: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """An env-like random walk (steps of up to ±0.5 N, ±3° pitch/roll) for warm-started solves."""
    rng = np.random.default_rng(seed)
    motor = np.full(params.n_shafts, params.pretension)
    pose = np.zeros(2)
    tensions, wrists = [], []
    for _ in range(steps):
        motor = np.clip(motor + rng.uniform(-0.5, 0.5, motor.shape), params.pretension, MAX_TENSION)
        pose = np.clip(pose + rng.uniform(-0.05, 0.05, 2), [-params.pitch_limit, -params.roll_limit],
                       [params.pitch_limit, params.roll_limit])  # fmt: skip
        tensions.append(transmitted_tension(motor, params))
        wrists.append([pose[0], pose[1], 0.0])
    return np.array(tensions), np.array(wrists)


def _stats(x: np.ndarray, length: float) -> dict[str, float]:
    out = {}
    for name, v in (("median", np.median(x)), ("p95", np.percentile(x, 95)), ("max", np.max(x))):
        out[f"{name}_mm"] = float(v)
        out[f"{name}_pct"] = float(100.0 * v / length)
    return out


def accuracy(params: HybridArmParams, tensions: np.ndarray, wrists: np.ndarray, payload: float) -> dict[str, Any]:
    length = params.backbone_length + params.wrist_length
    rows = {}
    configs = [("gravity_off", False, params), ("gravity_on", True, params)]
    if payload > 0:
        configs.append((f"gravity_on_payload_{payload:g}g", True, dataclasses.replace(params, payload_mass=payload)))
    for key, gravity, params in configs:
        rigid = _rigid(params)
        pcc = [solve_statics(t, params, gravity=gravity, wrist=w) for t, w in zip(tensions, wrists, strict=True)]
        pcc_tip = np.array([s.tip_position for s in pcc])
        rod = solve_statics_cosserat(tensions, params, gravity=gravity, wrist=wrists)
        row: dict[str, Any] = {
            "converged_pcc": int(sum(s.converged for s in pcc)),
            "converged_cosserat": int(np.sum(rod.converged)),
            "n": len(tensions),
            "cosserat": _stats(np.linalg.norm(rod.tip_position - pcc_tip, axis=-1), length),
            "twist_deg": {
                "median": float(np.degrees(np.median(np.abs(rod.total_twist)))),
                "max": float(np.degrees(np.max(np.abs(rod.total_twist)))),
            },
        }
        stiff = solve_statics_cosserat(tensions, rigid, gravity=gravity, wrist=wrists)
        row["rigid_torsion"] = _stats(np.linalg.norm(stiff.tip_position - pcc_tip, axis=-1), length)
        row["converged_rigid"] = int(np.sum(stiff.converged))
        rows[key] = row
    return rows


@dataclasses.dataclass(frozen=True)
class _WithGJ(HybridArmParams):
    """Until HybridArmParams carries ``backbone_GJ`` itself."""

    backbone_GJ: float | None = None


def _rigid(params: HybridArmParams) -> HybridArmParams:
    GJ = 1e6 * torsional_stiffness(params)
    if "backbone_GJ" in {f.name for f in dataclasses.fields(params)}:
        return dataclasses.replace(params, backbone_GJ=GJ)
    values = {f.name: getattr(params, f.name) for f in dataclasses.fields(params)}
    return _WithGJ(**values, backbone_GJ=GJ)


def _time(fn: Any) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def timing(params: HybridArmParams, tensions: np.ndarray, wrists: np.ndarray, walk_steps: int, repeats: int,
           seed: int) -> dict[str, Any]:  # fmt: skip
    n = len(tensions)
    batch_pcc = getattr(hybrid_arm, "solve_statics_batch", None)
    walk_t, walk_w = walk(params, walk_steps, seed + 1)

    def one_by_one(solve: Any) -> None:
        for t, w in zip(tensions, wrists, strict=True):
            solve(t, params, wrist=w)

    def walking(solve: Any) -> None:
        state = None
        for t, w in zip(walk_t, walk_w, strict=True):
            state = solve(t, params, wrist=w, guess=state)

    cases: dict[str, dict[str, Any]] = {
        "single, cold": {
            "pcc": lambda: one_by_one(solve_statics),
            "cosserat": lambda: one_by_one(solve_statics_cosserat),
            "per": n,
        },
        "single, warm walk": {
            "pcc": lambda: walking(solve_statics),
            "cosserat": lambda: walking(solve_statics_cosserat),
            "per": walk_steps,
        },
    }
    if batch_pcc is not None:
        cases[f"batched (N = {n}), cold"] = {
            "pcc": lambda: batch_pcc(tensions, params, wrist=wrists),
            "cosserat": lambda: solve_statics_cosserat(tensions, params, wrist=wrists),
            "per": n,
        }
    best = {name: {"pcc": math.inf, "cosserat": math.inf} for name in cases}
    for _ in range(repeats):  # interleaved, so a busy spell hits both models alike
        for name, case in cases.items():
            for model in ("pcc", "cosserat"):
                best[name][model] = min(best[name][model], _time(case[model]) / case["per"])
    out = {}
    for name, b in best.items():
        out[name] = {"pcc_ms": 1e3 * b["pcc"], "cosserat_ms": 1e3 * b["cosserat"], "ratio": b["cosserat"] / b["pcc"]}
    return out


def to_markdown(res: dict[str, Any]) -> str:
    lines = [
        f"Hybrid arm, dual segment with wrist: {res['n']} env-like actuations (seed {res['seed']}), "
        f"arm length {res['length_mm']:.1f} mm, GJ = {res['GJ']:.0f} N·mm² (ν = {res['poisson']}), "
        f"Cosserat with {res['steps_per_unit']} RKMK4 steps per unit, tol 1e-6 N·mm",
        "",
        "| gravity | model vs PCC | median mm (%L) | p95 mm (%L) | max mm (%L) | converged |",
        "|---|---|---|---|---|---|",
    ]
    for key, row in res["accuracy"].items():
        grav = key.replace("gravity_", "").replace("_payload_", ", payload ")
        for label, name, conv in (("Cosserat", "cosserat", "converged_cosserat"),
                                  ("Cosserat, rigid torsion", "rigid_torsion", "converged_rigid")):  # fmt: skip
            s = row[name]
            lines.append(
                f"| {grav} | {label} | {s['median_mm']:.2f} ({s['median_pct']:.2f} %) | {s['p95_mm']:.2f} "
                f"({s['p95_pct']:.2f} %) | {s['max_mm']:.2f} ({s['max_pct']:.2f} %) | "
                f"{row[conv]}/{row['n']} (PCC {row['converged_pcc']}/{row['n']}) |"
            )
        lines.append(f"| {grav} | twist, median / max | {row['twist_deg']['median']:.2f}° | | "
                     f"{row['twist_deg']['max']:.2f}° | |")  # fmt: skip
    lines += ["", "| solve (gravity on) | PCC ms | Cosserat ms | ratio (aim <= 10) |", "|---|---|---|---|"]
    for name, t in res["timing"].items():
        ok = "yes" if t["ratio"] <= AIM_RATIO else "no"
        lines.append(f"| {name} | {t['pcc_ms']:.3f} | {t['cosserat_ms']:.3f} | {t['ratio']:.1f} ({ok}) |")
    lines += ["", f"Machine: {res['machine']}"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=200, help="random actuations (default 200)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--walk-steps", type=int, default=100, help="steps of the warm-started walk")
    ap.add_argument("--repeats", type=int, default=3, help="interleaved timing runs; the minimum counts")
    ap.add_argument("--payload", type=float, default=20.0, help="g held at the jaw tip in a third row (0: none)")
    ap.add_argument("--quick", action="store_true", help="40 actuations, 20 walk steps, 1 repeat")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--md", type=Path, default=None)
    args = ap.parse_args(argv)
    if args.quick:
        args.n, args.walk_steps, args.repeats = 40, 20, 1
    params = HybridArmParams()
    tensions, wrists = actuations(params, args.n, args.seed)
    solve_statics_cosserat(tensions[0], params)  # first-call costs out of the timings
    from cj_envs.models.hybrid_arm_cosserat import DEFAULT_STEPS_PER_UNIT

    res = {
        "n": args.n,
        "seed": args.seed,
        "length_mm": params.backbone_length + params.wrist_length,
        "GJ": float(torsional_stiffness(params)),
        "poisson": getattr(params, "backbone_poisson", 0.33),
        "steps_per_unit": DEFAULT_STEPS_PER_UNIT,
        "accuracy": accuracy(params, tensions, wrists, args.payload),
        "timing": timing(params, tensions, wrists, args.walk_steps, args.repeats, args.seed),
        "machine": f"{platform.processor() or platform.machine()}, numpy {np.__version__}",
    }
    md = to_markdown(res)
    print(md)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(res, indent=2))
    if args.md:
        args.md.parent.mkdir(parents=True, exist_ok=True)
        args.md.write_text(md + "\n")
    return res


if __name__ == "__main__":
    main()
