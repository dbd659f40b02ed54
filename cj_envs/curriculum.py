"""Training curricula given as zoo ``env_wrapper`` entries (so rl_zoo3 and ``cj-envs train`` both apply them).

:class:`GoalToleranceCurriculum` tightens a reach task's success threshold over training, from
a loose tolerance the random policy sometimes meets (20 mm) to the task's own (2 mm): with a
sparse reward (``HybridArmReachGoal-v0``, −1 until the tip is within the threshold) the early
episodes then carry a learning signal, and HER's relabelled goals are judged with the threshold
of the moment (its ``compute_reward`` reads the env's ``success_threshold_mm``). In a config::

    env_wrapper:
      - cj_envs.curriculum.GoalToleranceCurriculum:
          start_mm: 20.0
          end_mm: 2.0
          steps: 20000

A curriculum belongs to training only: :func:`cj_envs.training.load_agent` leaves out wrappers
whose class has ``training_only = True``, so a trained policy is judged on the task's own
threshold (rl_zoo3's ``enjoy`` applies every wrapper, so its success counts are those of the
final threshold only once ``steps`` env steps have passed in that process).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym

__all__ = ["GoalToleranceCurriculum", "tolerance_at"]


def tolerance_at(step: int, *, start_mm: float, end_mm: float, steps: int) -> float:
    """The threshold (mm) after ``step`` env steps: geometric from ``start_mm`` to ``end_mm`` over
    ``steps`` steps (each halving of the tolerance takes equally long), then ``end_mm``."""
    if step <= 0:
        return float(start_mm)
    if step >= steps:
        return float(end_mm)
    return float(start_mm * math.exp(math.log(end_mm / start_mm) * step / steps))


class GoalToleranceCurriculum(gym.Wrapper):
    """Sets the wrapped env's ``success_threshold_mm`` (mm) from the env steps this wrapper has seen.

    ``start_mm`` > 0 and ``end_mm`` > 0 (either may be the larger), ``steps`` >= 1 env steps of
    this env (with several training envs, each counts its own). The threshold changes at resets
    only, so an episode is judged by one tolerance; ``info["success_threshold_mm"]`` reports it.
    """

    training_only = True

    def __init__(self, env: gym.Env, start_mm: float = 20.0, end_mm: float = 2.0, steps: int = 20_000) -> None:
        super().__init__(env)
        for name, value in (("start_mm", start_mm), ("end_mm", end_mm)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise ValueError(f"GoalToleranceCurriculum: {name} must be a finite number > 0 (mm), got {value!r}")
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
            raise ValueError(f"GoalToleranceCurriculum: steps must be an int >= 1 (env steps), got {steps!r}")
        if not hasattr(env.unwrapped, "success_threshold_mm"):
            raise ValueError(
                f"GoalToleranceCurriculum: {env.unwrapped.__class__.__name__} has no success_threshold_mm to vary"
            )
        self.start_mm, self.end_mm, self.steps = float(start_mm), float(end_mm), int(steps)
        self.n_steps = 0

    @property
    def threshold_mm(self) -> float:
        return tolerance_at(self.n_steps, start_mm=self.start_mm, end_mm=self.end_mm, steps=self.steps)

    def reset(self, **kwargs: Any) -> Any:
        self.env.unwrapped.success_threshold_mm = self.threshold_mm
        obs, info = self.env.reset(**kwargs)
        info["success_threshold_mm"] = self.env.unwrapped.success_threshold_mm
        return obs, info

    def step(self, action: Any) -> Any:
        self.n_steps += 1
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["success_threshold_mm"] = self.env.unwrapped.success_threshold_mm
        return obs, reward, terminated, truncated, info
