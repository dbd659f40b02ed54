"""Env steps/s of several envs measured in interleaved rounds (the MuJoCo bench scripts' speed tables).

On shared CPUs the load changes from second to second, so measuring env A for a few seconds and
then env B compares two machines. Here every round runs a window of each env in turn, Reacher-v5
first, and a row's ratio to Reacher-v5 is the median over the rounds of the ratio within a round.
"""

from __future__ import annotations

import time
from typing import Any

import gymnasium as gym
import numpy as np


def interleaved_rates(specs: list[tuple[str, str, dict[str, Any]]], *, seconds: float = 0.5, rounds: int = 7,
                      seed: int = 0) -> list[tuple[str, float, float]]:
    """(label, median steps/s, median ratio to the first spec) per ``(label, env_id, make kwargs)``
    of ``specs`` (the first is the yardstick), random actions, resets included."""
    envs = []
    for _, env_id, kwargs in specs:
        env = gym.make(env_id, **kwargs)
        env.action_space.seed(seed)
        pool = [env.action_space.sample() for _ in range(256)]
        env.reset(seed=seed)
        env.step(pool[0])
        envs.append([env, pool, 1])
    rates = np.zeros((rounds, len(specs)))
    for r in range(rounds):
        for i, item in enumerate(envs):
            env, pool, k = item
            n, t0 = 0, time.perf_counter()
            while n < 4 or time.perf_counter() - t0 < seconds:
                _, _, term, trunc, _ = env.step(pool[k % len(pool)])
                k += 1
                n += 1
                if term or trunc:
                    env.reset()
            rates[r, i] = n / (time.perf_counter() - t0)
            item[2] = k
    for env, _, _ in envs:
        env.close()
    ratios = rates / rates[:, :1]
    return [(label, float(np.median(rates[:, i])), float(np.median(ratios[:, i])))
            for i, (label, _, _) in enumerate(specs)]


def print_rates(rows: list[tuple[str, float, float]]) -> None:
    """The rows of :func:`interleaved_rates` as a markdown table."""
    print("| env | steps/s (median) | × Reacher-v5 (median of per-round ratios) |")
    print("|---|---|---|")
    for label, rate, ratio in rows:
        print(f"| {label} | {rate:.0f} | {ratio:.3f} |", flush=True)
