"""The paper's cascade controller for the pneumatic wrist (Haraguchi et al., Figs. 5-6).

Outer loop (here, at the env's control rate): PD on the cylinder positions X plus the model
feed-forward of eq. (4),

    F_ref = C Ẋ_ref + D s(Ẋ_ref) e^{2 mu theta_ref} + K(q_ref) + Kp (X_ref − X) + Kd (Ẋ_ref − Ẋ),

with s(·) a smoothed sign (tanh(v / v_eps)) so the friction feed-forward does not chatter
where a wire reverses. Inner loop: the PI force loop with derivative feed-forward, which the
env simulates at 1 kHz in ``action_mode="force"`` (the robot's low-level controller) — so this
agent drives envs made with ``action_mode="force"``.

The reference comes from the observation's preview: X_ref is the sample one control step
ahead (where the action is judged), Ẋ_ref its central difference. The model used for the
feed-forward is the env's *nominal* params (a randomized plant is unknown to the controller).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from cj_envs.models.pneumatic_wrist import WristParams, elastic_force, joint_position

__all__ = ["WristCascadeController"]


class WristCascadeController:
    """Outer PD + eq. (4) feed-forward; the env's inner PI force loop does the rest.

    Gains: ``kp`` in N/mm, ``kd`` in N·s/mm, ``v_eps`` in mm/s (the smoothing of sgn), and
    ``friction_ff`` scales the friction feed-forward (1 = the paper's model).
    """

    name = "cascade"

    def __init__(self, kp: float = 5.0, kd: float = 0.1, v_eps: float = 0.5, friction_ff: float = 0.9) -> None:
        for key, v in (("kp", kp), ("kd", kd), ("v_eps", v_eps), ("friction_ff", friction_ff)):
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{key} must be finite and >= 0, got {v!r}")
        self.kp, self.kd, self.v_eps, self.friction_ff = float(kp), float(kd), float(v_eps), float(friction_ff)
        self.params: WristParams | None = None
        self.dt = 0.02
        self.n_preview = 0

    @property
    def gains(self) -> dict[str, float]:
        """``kp``, ``kd``, ``v_eps``, ``friction_ff``: what a leaderboard row records of this agent."""
        return {"kp": self.kp, "kd": self.kd, "v_eps": self.v_eps, "friction_ff": self.friction_ff}

    def reset(self, env: Any, obs: Any, info: Mapping[str, Any]) -> None:
        base = env.unwrapped
        if getattr(base, "action_mode", None) != "force":
            raise ValueError(
                "WristCascadeController drives the force references of the inner PI loop: make the env with "
                "action_mode='force'"
            )
        if base.n_preview < 2:
            raise ValueError("WristCascadeController needs n_preview >= 2 (the reference one and two steps ahead)")
        self.params = base.nominal_params
        self.dt = base.dt
        self.n_preview = base.n_preview

    def force_reference(self, obs: np.ndarray) -> np.ndarray:
        """F_ref (N) for one observation of ``WristSuture``."""
        p = self.params
        if p is None:
            raise RuntimeError("call reset(env, obs, info) before act()")
        obs = np.asarray(obs, dtype=float)
        X, X_dot = obs[0:4], obs[4:8]
        refs = obs[20:].reshape(self.n_preview + 1, 4)
        X_ref = refs[1]
        X_ref_dot = (refs[2] - refs[0]) / (2.0 * self.dt)
        q_ref = joint_position(X_ref, p)
        friction = p.D * np.tanh(X_ref_dot / self.v_eps) * np.exp(2.0 * p.mu * q_ref[1])
        ff = p.C * X_ref_dot + self.friction_ff * friction + elastic_force(q_ref, p)
        return ff + self.kp * (X_ref - X) + self.kd * (X_ref_dot - X_dot)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.clip(self.force_reference(obs) / self.params.max_force, -1.0, 1.0).astype(np.float32)
