"""Cross-validation and speed of the hybrid arm's MuJoCo backend (issue 11, S).

Rest states of random static actuations (motor tensions 2-50 N through the guide tubes, wrist
pitch ±90°, roll ±180°, insertion 0-60 mm, gravity on, a payload of 0-200 g at the jaw tip) from
the straight arm, MuJoCo against ``solve_statics`` (PCC, the paper's model) and the Cosserat rod;
tip and disk differences in mm and % of the 143 mm arm (backbone + wrist), for each chain
(links per unit, torsion). Then env steps per second of HybridArmReach-v0 on the mujoco backend
(quasi-static and dynamic) next to Gymnasium's Reacher-v5, in the same run.

Then (``--contact``) the port scene's settle under contact: HybridArmReachPort-v0 driven 30 steps
straight into the tissue block and 70 random steps, per control step the settle steps, whether it
settled at its cap, the block's mount force F and the chatter, the spread (std) of the
instantaneous contact-force sum over 50 further MuJoCo steps from the step's rest state.

    OMP_NUM_THREADS=1 .venv/bin/python scripts/bench_mujoco_hybrid_arm.py [--n 200] [--seed 0] [--contact]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import gymnasium as gym
import numpy as np

import cj_envs
from cj_envs.backends.hybrid_arm import Actuation
from cj_envs.backends.mujoco_hybrid_arm import MujocoHybridArmBackend
from cj_envs.models.hybrid_arm import HybridArmParams, solve_statics, transmitted_tension

#: (torsion, links per unit, chord correction); the uncorrected row shows what the correction buys
CHAINS = [("elastic", 1, True), ("elastic", 2, True), ("rigid", 1, False), ("rigid", 1, True), ("rigid", 2, True),
          ("rigid", 4, True)]


def cases(n: int, seed: int):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield (Actuation(tensions=rng.uniform(2, 50, 6), pitch=rng.uniform(-np.pi / 2, np.pi / 2),
                         roll=rng.uniform(-np.pi, np.pi), insertion=rng.uniform(0, 60)), rng.uniform(0, 200))


def cross_validate(n: int, seed: int) -> None:
    p0 = HybridArmParams()
    length = p0.backbone_length + p0.wrist_length
    refs = {"pcc": [], "cosserat": []}
    todo = list(cases(n, seed))
    for act, payload in todo:
        p = dataclasses.replace(p0, payload_mass=payload)
        for kin in refs:
            refs[kin].append(solve_statics(transmitted_tension(act.tensions, p), p, insertion=act.insertion,
                                           wrist=act.wrist, kinematics=kin))
    print(f"{n} actuations, gravity on, payload 0-200 g; % of {length:.0f} mm")
    print("| chain (torsion, links/unit, chord corr.) | vs | tip median | tip p95 | tip max | disks p95 | unsettled "
          "| ms/solve |")
    print("|---|---|---|---|---|---|---|---|")
    for torsion, k, corrected in CHAINS:
        be = MujocoHybridArmBackend(p0, torsion=torsion, links_per_unit=k, chord_correction=corrected)
        states, t0 = [], time.perf_counter()
        for act, payload in todo:
            be.set_params(dataclasses.replace(p0, payload_mass=payload))
            states.append(be.equilibrium(act, warm_start=False))
        ms = (time.perf_counter() - t0) / n * 1e3
        unsettled = sum(not s.converged for s in states)
        for kin, ref in refs.items():
            ok = [(s, r) for s, r in zip(states, ref, strict=True) if r.converged]
            tip = np.array([np.linalg.norm(s.tip_frame[:3, 3] - r.tip_frame[:3, 3]) for s, r in ok])
            disk = np.array([np.max(np.linalg.norm(s.disk_frames[:, :3, 3] - r.disk_frames[:, :3, 3], axis=-1))
                             for s, r in ok])
            q = [np.median(tip), np.percentile(tip, 95), tip.max()]
            cells = " | ".join(f"{v:.2f} mm ({100 * v / length:.2f} %)" for v in q)
            label = f"{torsion}, {k}, {'yes' if corrected else 'no'}"
            print(f"| {label} | {kin} ({len(ok)}) | {cells} | {np.percentile(disk, 95):.2f} mm | {unsettled} "
                  f"| {ms:.1f} |")


def steps_per_second(make, steps: int = 300) -> float:
    env = make()
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(steps)]
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    rate = steps / (time.perf_counter() - t0)
    env.close()
    return rate


def speed() -> None:
    gym.register_envs(cj_envs)
    rows = {
        "Reacher-v5": lambda: gym.make("Reacher-v5"),
        "HybridArmReach-v0 mujoco (quasi-static)": lambda: gym.make("cj_envs/HybridArmReach-v0", backend="mujoco"),
        "HybridArmReach-v0 mujoco (dynamic, 0.02 s/step)": lambda: gym.make(
            "cj_envs/HybridArmReach-v0", backend="mujoco", backend_kwargs={"dynamic": True}),
        "HybridArmReach-v0 analytic": lambda: gym.make("cj_envs/HybridArmReach-v0"),
    }
    rates = {name: np.median([steps_per_second(make) for _ in range(3)]) for name, make in rows.items()}
    print("| env | steps/s (median of 3) | × Reacher-v5 |")
    print("|---|---|---|")
    for name, rate in rates.items():
        print(f"| {name} | {rate:.0f} | {rate / rates['Reacher-v5']:.3f} |")


def contact(seed: int = 0, push_steps: int = 30, random_steps: int = 70, **env_kwargs) -> None:
    import mujoco

    env = gym.make("cj_envs/HybridArmReachPort-v0", **env_kwargs)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    be = env.unwrapped.backend
    push = np.zeros(9, dtype=np.float32)
    push[8] = 1.0
    rows = []
    for t in range(push_steps + random_steps):
        t0 = time.perf_counter()
        _, _, _, _, info = env.step(push if t < push_steps else env.action_space.sample())
        ms = (time.perf_counter() - t0) * 1e3
        if info["tissue_force_n"] <= 0.0 and info["contact_normal_force_n"] <= 0.0:
            rows.append((info["settle_steps"], info["settled"], 0.0, 0.0, ms, False))
            continue
        m, d = be.sim.model, be.sim.data  # probe on a copy: the env's state stays the step's
        probe = mujoco.MjData(m)
        probe.qpos[:], probe.ctrl[:], probe.xfrc_applied[:] = d.qpos, d.ctrl, d.xfrc_applied
        forces = []
        for _ in range(50):
            mujoco.mj_step(m, probe)
            total, f = 0.0, np.zeros(6)
            for i in range(probe.ncon):
                if be.sim.tissue_geom in (probe.contact[i].geom1, probe.contact[i].geom2):
                    mujoco.mj_contactForce(m, probe, i, f)
                    total += abs(f[0])
            forces.append(total)
        rows.append((info["settle_steps"], info["settled"], info["tissue_force_n"], float(np.std(forces)), ms, True))
    touching = [r for r in rows if r[5]]
    free = [r for r in rows if not r[5]]
    cap = be.max_settle_steps
    print(f"port env, seed {seed}: {push_steps} steps pushing in, {random_steps} random; cap {cap} MuJoCo steps")
    print("| steps | n | settle steps median / p95 | at the cap | F median / max (N) | chatter std median / max (N) "
          "| ms/step median |")
    print("|---|---|---|---|---|---|---|")
    for name, rs in (("touching the tissue", touching), ("not touching it (the cannula may)", free)):
        if not rs:
            continue
        a = np.array([r[:5] for r in rs], dtype=float)
        print(f"| {name} | {len(rs)} | {np.median(a[:, 0]):.0f} / {np.percentile(a[:, 0], 95):.0f} | "
              f"{int(np.sum(a[:, 1] == 0))} | {np.median(a[:, 2]):.3f} / {a[:, 2].max():.3f} | "
              f"{np.median(a[:, 3]):.2g} / {a[:, 3].max():.2g} | {np.median(a[:, 4]):.1f} |")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--contact", action="store_true", help="only the port scene's contact settle")
    args = ap.parse_args()
    if args.contact:
        contact(args.seed)
    else:
        cross_validate(args.n, args.seed)
        speed()
