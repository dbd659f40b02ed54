"""An SB3 ``VecEnv`` over a Gymnasium ``VectorEnv`` (our native batched vector envs).

Stable-Baselines3 has its own vector API and no adapter for Gymnasium's: it wants envs reset in
the step that ends their episode, the last observation in ``info["terminal_observation"]``,
``info["TimeLimit.truncated"]`` for bootstrapping on time limits, ``dones`` rather than
terminated/truncated, and a list of per-env info dicts. :class:`SB3VecEnv` gives it that from a
Gymnasium vector env created with ``autoreset_mode="same_step"``::

    from cj_envs.sb3_vec_env import SB3VecEnv, make_sb3_vec_env
    venv = make_sb3_vec_env("cj_envs/HelicalReach-v0", n_envs=16, seed=0)   # native, batched
    model = PPO("MlpPolicy", VecMonitor(venv))

``cj-envs train`` uses it when a config asks for ``n_envs > 1`` and has no ``env_wrapper``
(single-env wrappers cannot wrap a batched env: those configs keep SB3's ``DummyVecEnv``).

``env_method`` and ``get_attr`` reach the vector env, or else the single env it was built from
(its ``template``): that serves stateless queries such as HER's ``compute_reward``; there are no
per-env objects whose state a method could change, so ``set_attr`` only sets attributes of the
vector env itself.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

__all__ = ["SB3VecEnv", "make_sb3_vec_env"]


def _split_infos(infos: Mapping[str, Any], n: int, keys: Iterable[str] | None, skip: set[str]) -> list[dict]:
    """Gymnasium's vector info (arrays + ``_key`` masks) → a list of per-env dicts."""
    out: list[dict[str, Any]] = [{} for _ in range(n)]
    wanted = None if keys is None else set(keys)
    for key, value in infos.items():
        if key.startswith("_") or key in skip or (wanted is not None and key not in wanted):
            continue
        mask = infos.get(f"_{key}")
        if isinstance(value, Mapping):
            sub = _split_infos(value, n, None, set())
            for i in range(n) if mask is None else np.flatnonzero(mask):
                out[i][key] = sub[i]
            continue
        arr = np.asarray(value) if not isinstance(value, np.ndarray) else value
        for i in range(n) if mask is None else np.flatnonzero(mask):
            v = arr[i]
            out[i][key] = v.item() if isinstance(v, np.generic) else v
    return out


class SB3VecEnv(VecEnv):
    """SB3's vector API over a Gymnasium vector env in same-step autoreset mode.

    ``info_keys``: the info keys copied into SB3's per-env info dicts every step (default all;
    ``terminal_observation`` and ``TimeLimit.truncated`` are always there at episode ends).
    Copying every key costs about a microsecond per key and env, so training with many envs
    may keep only what its callbacks read (``("is_success",)`` for the success rate).
    """

    def __init__(self, venv: VectorEnv, *, info_keys: Sequence[str] | None = None) -> None:
        mode = venv.metadata.get("autoreset_mode")
        if mode != AutoresetMode.SAME_STEP:
            raise ValueError(
                f"SB3VecEnv needs a vector env in same-step autoreset mode (SB3 resets in the step that "
                f"ends an episode), got {mode}; create it with autoreset_mode='same_step'"
            )
        self.venv = venv
        self.info_keys = None if info_keys is None else tuple(info_keys)
        self._actions: np.ndarray | None = None
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)

    # --- the SB3 API ------------------------------------------------------------------------
    def reset(self):
        seeds = list(self._seeds)
        options = self._options
        if any(o != options[0] for o in options):
            raise ValueError("SB3VecEnv: per-env reset options must be equal (one vector env reset)")
        seed_arg = None if all(s is None for s in seeds) else seeds
        obs, infos = self.venv.reset(seed=seed_arg, options=dict(options[0]) or None)
        self.reset_infos = _split_infos(infos, self.num_envs, self.info_keys, set())
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        actions, self._actions = self._actions, None
        obs, rewards, terminated, truncated, infos = self.venv.step(actions)
        dones = terminated | truncated
        out = _split_infos(infos, self.num_envs, self.info_keys, {"final_obs", "final_info"})
        if dones.any():
            final_obs = infos["final_obs"]
            final_info = infos.get("final_info", {})
            finals = _split_infos(final_info, self.num_envs, self.info_keys, set()) if final_info else None
            for i in np.flatnonzero(dones):
                # as DummyVecEnv: the step's info holds the episode's last info, the reset's goes
                # to reset_infos
                self.reset_infos[i] = out[i]
                out[i] = dict(finals[i]) if finals is not None else {}
                out[i]["terminal_observation"] = final_obs[i]
                out[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, rewards.astype(np.float32), dones, out

    def close(self) -> None:
        self.venv.close()

    def _targets(self, attr_name: str) -> Any:
        if hasattr(self.venv, attr_name):
            return self.venv
        template = getattr(self.venv, "template", None)
        if template is not None and hasattr(template, attr_name):
            return template
        raise AttributeError(f"neither the vector env nor its single env has attribute {attr_name!r}")

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        if attr_name == "render_mode":
            return [None] * len(self._get_indices(indices))
        value = getattr(self._targets(attr_name), attr_name)
        return [value] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        if indices is not None and len(self._get_indices(indices)) != self.num_envs:
            raise ValueError("SB3VecEnv.set_attr sets an attribute of the whole vector env, not of some envs")
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list:
        method = getattr(self._targets(method_name), method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False] * len(self._get_indices(indices))

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None] * self.num_envs

    def _get_indices(self, indices: VecEnvIndices) -> Iterable[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return list(indices)


def make_sb3_vec_env(
    env_id: str,
    n_envs: int,
    *,
    seed: int | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    info_keys: Sequence[str] | None = None,
) -> SB3VecEnv:
    """The native vector env of ``env_id`` (``gym.make_vec``, same-step autoreset) as an SB3
    ``VecEnv``; ``seed`` seeds env ``i`` with ``seed + i`` at the first reset, as SB3's
    ``make_vec_env`` does."""
    import gymnasium as gym

    import cj_envs  # noqa: F401  (registers the IDs)

    venv = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point",
                        autoreset_mode="same_step", **dict(env_kwargs or {}))
    env = SB3VecEnv(venv, info_keys=info_keys)
    if seed is not None:
        env.seed(seed)
    return env
