"""Baseline agents (installed as ``cj_envs.agents``): classical controllers and planners.

Every agent follows :class:`cj_envs.evaluation.Agent` (``reset(env, obs, info)``,
``act(obs)``, ``name``). :data:`CLASSICAL` tells the CLI and the benchmarks which agents run
on which env ID and with which env kwargs they need; :func:`make_agent` builds one by name.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["CLASSICAL", "make_agent", "agents_for"]

#: (env ID, agent name) → ("module:Class", constructor kwargs, env kwargs the agent needs)
CLASSICAL: dict[tuple[str, str], tuple[str, dict[str, Any], dict[str, Any]]] = {
    ("cj_envs/WristSutureForce-v0", "cascade"): ("cj_envs.agents.wrist_cascade:WristCascadeController", {}, {}),
    ("cj_envs/WristSuture-v0", "cascade"): (
        "cj_envs.agents.wrist_cascade:WristCascadeController", {}, {"action_mode": "force"},
    ),
    ("cj_envs/HybridArmReach-v0", "dls_ik"): ("cj_envs.agents.hybrid_arm_ik:HybridArmDLSIK", {}, {}),
    ("cj_envs/HybridArmReachGoal-v0", "dls_ik"): ("cj_envs.agents.hybrid_arm_ik:HybridArmDLSIK", {}, {}),
    ("cj_envs/HybridArmReachGoalDense-v0", "dls_ik"): ("cj_envs.agents.hybrid_arm_ik:HybridArmDLSIK", {}, {}),
    ("cj_envs/NotchedTubeReach-v0", "inverse"): ("cj_envs.agents.notched_tube_inverse:NotchedTubeInverseController",
                                                {}, {}),
    ("cj_envs/NotchedTubeReach-v0", "inverse_feedback"): (
        "cj_envs.agents.notched_tube_inverse:NotchedTubeInverseController", {"feedback_gain": 0.5}, {},
    ),
    ("cj_envs/NotchedTubeReachDelta-v0", "inverse"): (
        "cj_envs.agents.notched_tube_inverse:NotchedTubeInverseController", {}, {},
    ),
    ("cj_envs/NotchedTubeReachDelta-v0", "inverse_feedback"): (
        "cj_envs.agents.notched_tube_inverse:NotchedTubeInverseController", {"feedback_gain": 0.5}, {},
    ),
    ("cj_envs/LatticeShape-v0", "planner"): ("cj_envs.agents.lattice_planner:LatticePlanner", {}, {}),
    ("cj_envs/LatticeShapeDiscrete-v0", "planner"): ("cj_envs.agents.lattice_planner:LatticePlanner", {}, {}),
    ("cj_envs/LatticeShapeCycles-v0", "planner"): ("cj_envs.agents.lattice_planner:LatticeCyclePlanner", {}, {}),
    ("cj_envs/LatticeShapeCyclesBox-v0", "planner"): ("cj_envs.agents.lattice_planner:LatticeCyclePlanner", {}, {}),
    ("cj_envs/HelicalReach-v0", "inverse"): ("cj_envs.agents.helical_inverse:HelicalInverseController", {}, {}),
    ("cj_envs/HelicalReach-v0", "inverse_feedback"): (
        "cj_envs.agents.helical_inverse:HelicalInverseController", {"feedback_gain": 0.7}, {},
    ),
    ("cj_envs/HelicalReach2-v0", "inverse"): ("cj_envs.agents.helical_inverse:HelicalInverseController", {}, {}),
    ("cj_envs/HelicalReach2-v0", "inverse_feedback"): (
        "cj_envs.agents.helical_inverse:HelicalInverseController", {"feedback_gain": 0.7}, {},
    ),
}


def agents_for(env_id: str) -> list[str]:
    """Names of the classical agents available for ``env_id`` (``random`` always is)."""
    return sorted({name for (eid, name) in CLASSICAL if eid == env_id} | {"random"})


def make_agent(env_id: str, name: str, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
    """(agent, env kwargs it needs) for classical agent ``name`` on ``env_id``."""
    if name == "random":
        from cj_envs.evaluation import RandomAgent

        return RandomAgent(**kwargs), {}
    key = (env_id, name)
    if key not in CLASSICAL:
        raise ValueError(f"no agent {name!r} for {env_id}; available: {', '.join(agents_for(env_id))}")
    path, defaults, env_kwargs = CLASSICAL[key]
    module, _, attr = path.partition(":")
    cls = getattr(importlib.import_module(module), attr)
    return cls(**{**defaults, **kwargs}), dict(env_kwargs)
