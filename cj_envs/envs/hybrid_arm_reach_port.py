"""``cj_envs/HybridArmReachPort-v0``: the hybrid arm enters through a trocar port and reaches
targets behind a soft tissue block, in MuJoCo.

## Description

The arm, its drive and its observation (plus the tissue's force) are those of ``cj_envs/HybridArmReach-v0``
(:mod:`cj_envs.envs.hybrid_arm_reach`), simulated by the MuJoCo backend
(:mod:`cj_envs.backends.mujoco_hybrid_arm`; MuJoCo only) in a surgical scene
(:class:`~cj_envs.models.mjcf.hybrid_arm.PortScene`):

* a trocar cannula round the insertion axis, 20-50 mm along z (inner radius 7.8 mm: 0.8 mm of
  clearance round the 14 mm disks), so the part of the arm still inside it cannot bend freely
  and the arm pivots where it leaves it;
* a tissue block (28 × 60 × 12 mm, its near face at z = 176 mm) on the insertion axis, in
  front of the straight arm's tip.

Targets lie *behind* the block: sampled as in the reach env (a random actuation's tip, so
reachable) but kept only when the tip is beyond the block's near face, at least
``target_clearance_mm`` outside the block, and the whole arm of that actuation (disks, wrist,
jaws; solved without contact) clears the block by a disk radius: a way round exists. The arm
must bend round the block's edge; it may touch the tissue, but pushing harder than
``contact_threshold_n`` costs reward.

Contact model -- what it is: MuJoCo's soft contacts with Coulomb friction on elliptic cones
(``condim`` 3; ``tissue_friction`` 0.3 on the tissue, ``cannula_friction`` 0.1 in the cannula)
and MuJoCo's noslip post-solve, so a pressed arm sticks instead of creeping, between the arm's
disks, the shaft bundle's envelope (a capsule of the wiring radius plus half a shaft round every
link), the pitch link, the jaws and the scene; the block is rigid but mounted on three spring
slides of ``tissue_stiffness`` (0.5 N/mm per axis), so the force grows with how far the arm
pushes it and the quasi-static rest state is a force balance. Pressed on the block, the settle
reaches its tolerance: in ``scripts/bench_mujoco_hybrid_arm.py --contact`` (30 steps pushing in,
70 random) 87 of 88 steps in contact settled, median 99 MuJoCo steps (p95 182; the 600-step cap
was hit on the step of first impact), where pyramidal cones without noslip and a frictionless
cannula ended 50 of 88 at the cap (median 600) in a creeping limit cycle; steps touching only
the cannula take ~160. An unsettled step in contact keeps its state (``settled`` False in
``info``). The contact itself is soft (MuJoCo's constraint impedance relative to the settle's
rescaled masses): a link envelope sinks ~1 mm into the block at 0.15 N, in series with the
mount's 2 mm/N; the cannula is a ring of 12 flat boxes, whose seams a disk can rest on. With
``dynamic=True`` the block's mount is an oscillator of 400 rad/s (a 3.1 g block, ζ = 1.5), stable
at the dynamic model's 20/3 ms step. What it is not: a deformable continuum -- no local
indentation field, no tissue strain, stress, tearing, puncture or viscoelastic relaxation;
the block's stiffness is one lumped number (soft tissue is 0.1-1 N/mm at this scale, its
range unmeasured for this robot); no contact between the arm's own parts.

## Action Space

The reach env's: ``Box(-1, 1, (9,), float32)``, increments of the six motor tensions (N),
wrist pitch and roll (rad) and the insertion (mm) (see :mod:`cj_envs.envs.hybrid_arm_reach`).

| Num   | Action                                   | Min | Max | Unit |
|-------|------------------------------------------|-----|-----|------|
| 0-5   | shaft tension at the motor, shafts 1-6   | -1  | 1   | N    |
| 6     | wrist pitch                              | -1  | 1   | rad  |
| 7     | wrist roll                               | -1  | 1   | rad  |
| 8     | insertion                                | -1  | 1   | mm   |

## Observation Space

``observe_contact=True`` (default): ``Box((34,), float32)``, the reach env's 33 entries (tip,
target, error, soft-saturated error (mm, –), approach directions, the set points (N, rad, mm)
and the marker disks (mm)) and, last, block ``contact``: the force F the tissue block carries
(N, in [0, 50]; clipped above, ``obs_clipped`` then True). The reward's contact term is a
function of F, which the arm's shape alone does not give (the block's push depends on where the
arm touches it), so the policy sees what it is penalised for. ``observe_contact=False``: the
reach env's ``Box((33,), float32)`` exactly, F only in ``info``. The block does not move between
episodes, so a policy learns where it is. ``observation_blocks(obs)`` splits either.

## Rewards

``reward = reward_distance + reward_contact`` (``reward_orientation`` too with
``approach_direction``): ``reward_distance = −distance_weight · d`` (d = tip error, mm) and
``reward_contact = −contact_weight · max(0, F − contact_threshold_n)``, F the force the tissue
block carries (N): its spring mount's stiffness times its displacement, which at rest is the
arm's total contact force on it (at rest the sum of the contacts' normal forces is within a few
% of it, friction making the difference; ``info["contact_normal_force_n"]`` has that
instantaneous sum, which in dynamic mode differs). ``info`` holds every term, ``tissue_force_n``,
``contact_normal_force_n``, ``contact_penalty_active`` (F > threshold),
``tissue_displacement_mm`` (3,), ``settle_steps``,
``settled`` and the reach env's terms (``tip_error_mm``, ``is_success``, ``solver_failed``, …).

## Starting State

Every shaft at the pretension, wrist straight, insertion 0: the arm's tip is inside the
cannula's reach, short of the block.

## Episode End

No termination; truncation after 100 steps (``max_episode_steps``).

## Arguments

The reach env's (``action_mode``, ``success_threshold_mm``, weights, steps, ``max_tension``,
``randomization``, ``params``, ``backend_kwargs`` …) and:

* ``contact_threshold_n`` (0.5 N): the force the tissue takes without penalty;
* ``contact_weight`` (2.0 per N above it);
* ``target_clearance_mm`` (3.0): how far outside the block a target lies at least;
* ``observe_contact`` (True): F as the observation's last entry (see above);
* ``dynamic`` (False): with True, each step advances 0.02 s of real-time dynamics (no settle;
  the arm sways, the contact force is the instantaneous one; see the backend);
* ``scene`` (a :class:`~cj_envs.models.mjcf.hybrid_arm.PortScene`, default the one above);
* ``render_mode="rgb_array"``: MuJoCo's 640 × 480 frame (arm, shafts, cannula, tissue, the green
  target) from the ``side`` camera.

``backend`` must be ``"mujoco"`` (a ``ValueError`` otherwise).

## Version History

* v0: initial version.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces

from cj_envs.envs.hybrid_arm_reach import HybridArmReachEnv, _flag, _number
from cj_envs.evaluation import EvalProtocol
from cj_envs.models.mjcf.hybrid_arm import PortScene

__all__ = ["HybridArmReachPortEnv"]

_MAX_TARGET_TRIES = 400
#: N, the contact block's upper bound in the observation (F above it is clipped)
CONTACT_OBS_MAX_N = 50.0


class HybridArmReachPortEnv(HybridArmReachEnv):
    """Reach round a soft tissue block through a trocar port (see the module docstring)."""

    eval_protocol = EvalProtocol(
        n_episodes=50,
        seed=3_500,
        primary_metric="success",
        higher_is_better=True,
        report_metrics=("success", "final_error_mm_median", "final_error_mm", "max_tissue_force_n"),
        description="50 fixed-seed targets behind the tissue block, 100 steps; success = final tip error < 2 mm",
    )
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        *,
        contact_threshold_n: float = 0.5,
        contact_weight: float = 2.0,
        target_clearance_mm: float = 3.0,
        dynamic: bool = False,
        observe_contact: bool = True,
        scene: PortScene | None = None,
        backend: str = "mujoco",
        backend_kwargs: Mapping[str, Any] | None = None,
        **kwargs: Any,
    ) -> None:
        if backend != "mujoco":
            raise ValueError(f"HybridArmReachPort-v0 needs backend='mujoco' (contact with the port and the tissue), "
                             f"got backend={backend!r}")
        self.contact_threshold_n = _number("contact_threshold_n", contact_threshold_n, low=0.0, low_open=False)
        self.contact_weight = _number("contact_weight", contact_weight, low=0.0, low_open=False)
        self.target_clearance_mm = _number("target_clearance_mm", target_clearance_mm, low=0.0, low_open=False)
        dynamic = _flag("dynamic", dynamic)
        self.observe_contact = _flag("observe_contact", observe_contact)
        # the observation's blocks (read by the reach env's space and observation_blocks)
        self._FLAT = HybridArmReachEnv._FLAT + (("contact",) if self.observe_contact else ())
        self._reach_space: spaces.Box | None = None
        scene = PortScene() if scene is None else scene
        if not isinstance(scene, PortScene):
            raise TypeError(f"scene must be a PortScene, got {type(scene).__name__}")
        if backend_kwargs is not None and not isinstance(backend_kwargs, Mapping):
            raise TypeError(f"backend_kwargs must be a mapping, got {type(backend_kwargs).__name__}")
        bk = dict(backend_kwargs or {})
        for key in ("scene", "dynamic"):
            if key in bk:
                raise ValueError(f"give {key!r} as the env's argument, not in backend_kwargs")
        bk.update(scene=scene, dynamic=dynamic)
        bk.setdefault("max_settle_steps", 600)  # in sustained contact the settle ends at its cap (backend)
        self.scene = scene
        self.dynamic = dynamic
        super().__init__(backend=backend, backend_kwargs=bk, **kwargs)
        self._max_force = 0.0

    # --- the observation ----------------------------------------------------------------------
    def _bounds(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        bounds = super()._bounds()
        bounds["contact"] = (np.zeros(1), np.array([CONTACT_OBS_MAX_N]))
        return bounds

    def _observe(self, arm: Mapping[str, np.ndarray], target: np.ndarray, target_approach: np.ndarray,
                 command: np.ndarray) -> tuple[Any, np.ndarray]:
        """The reach env's observation, then (``observe_contact``) the block's force F (N)."""
        if not self.observe_contact:
            return super()._observe(arm, target, target_approach, command)
        full = self.observation_space
        if getattr(self, "_reach_space", None) is None:
            self._reach_space = spaces.Box(full.low[:-1], full.high[:-1], dtype=np.float32)
        # the reach env's blocks, clipped to their own bounds (it reads both attributes)
        self._FLAT, self.observation_space = HybridArmReachEnv._FLAT, self._reach_space
        try:
            obs, clipped = super()._observe(arm, target, target_approach, command)
        finally:
            self._FLAT, self.observation_space = HybridArmReachEnv._FLAT + ("contact",), full
        force = np.full((len(obs), 1), float(self.backend.tissue_contact_force()))
        contact = np.clip(force, 0.0, CONTACT_OBS_MAX_N).astype(np.float32)
        return np.concatenate([obs, contact], axis=-1), clipped | (force[:, 0] > CONTACT_OBS_MAX_N)

    # --- the scene's geometry ----------------------------------------------------------------
    def _block(self, inflate: float) -> tuple[np.ndarray, np.ndarray]:
        c = np.asarray(self.scene.tissue_centre, dtype=float)
        h = np.asarray(self.scene.tissue_half_size, dtype=float) + inflate
        return c - h, c + h

    def _inside(self, points: np.ndarray, inflate: float) -> np.ndarray:
        lo, hi = self._block(inflate)
        return np.all((points >= lo) & (points <= hi), axis=-1)

    def _target_ok(self, state: Any) -> bool:
        """Behind the block's near face, clear of it, and the arm of that actuation clear of it."""
        tip = state.tip_frame[:3, 3]
        near_face = self.scene.tissue_centre[2] - self.scene.tissue_half_size[2]
        if tip[2] <= near_face or self._inside(tip, self.target_clearance_mm):
            return False
        radius = 0.5 * self.nominal_params.disk_diameter
        body = np.concatenate([state.disk_frames[:, :3, 3], state.jaw_points, state.roll_frame[None, :3, 3]])
        return not np.any(self._inside(body, radius))

    # --- gym API --------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super(HybridArmReachEnv, self).reset(seed=seed)
        randomized = self._begin_episode()
        target, target_approach = self._reset_options(options)
        if target is None:
            for _ in range(_MAX_TARGET_TRIES):
                command = self._sample_command()
                goal = self.backend.equilibrium(self._actuation(command), warm_start=False, contact=False)
                if goal.converged and self._target_ok(goal):
                    break
            else:
                raise RuntimeError(f"no target behind the tissue block in {_MAX_TARGET_TRIES} tries")
            self._target = goal.tip_frame[:3, 3].copy()
            self._target_approach = goal.tip_frame[:3, 2].copy()
            self.target_command = command
        else:
            self.target_command = None
            self._target = target
        if target_approach is not None:
            self._target_approach = target_approach
        start = self._sample_command() if self.random_start else self._home_command()
        self._command = start
        self.backend.reset(actuation=self._actuation(start))
        self._trace = [self.backend.tip_position()]
        self._max_force = 0.0
        obs, info = self._observe_single()
        info.update(self._contact_terms())
        info["randomized"] = randomized
        self._last_info = info
        return obs, info

    def _contact_terms(self) -> dict[str, Any]:
        be = self.backend
        force = float(be.tissue_contact_force())
        self._max_force = max(self._max_force, force)
        excess = max(0.0, force - self.contact_threshold_n)
        return {"tissue_force_n": force, "contact_normal_force_n": float(be.contact_normal_force()),
                "contact_penalty_active": bool(excess > 0),
                "reward_contact": -self.contact_weight * excess,
                "tissue_displacement_mm": be.tissue_displacement(), **be.settle_info()}

    def step(self, action: np.ndarray):
        obs, reward, terminated, truncated, info = super().step(action)
        terms = self._contact_terms()
        info.update(terms)
        self._last_info = info
        return obs, float(reward + terms["reward_contact"]), terminated, truncated, info

    def episode_metrics(self, infos: Any) -> dict[str, float]:
        """The reach env's metrics and ``max_tissue_force_n`` (N, over the episode's steps)."""
        out = super().episode_metrics(infos)
        if infos:
            out["max_tissue_force_n"] = float(max(i.get("tissue_force_n", 0.0) for i in infos))
        return out

    # --- rendering --------------------------------------------------------------------------------
    def _render_frame(self) -> np.ndarray:
        return self.backend.render(640, 480, camera="side", target=self._target)
