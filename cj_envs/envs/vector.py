"""The base class of the native (batched) vector envs.

Every registered ID has a ``vector_entry_point``: a :class:`gymnasium.vector.VectorEnv` that
steps ``num_envs`` copies of the env in batched numpy, with the dynamics, rewards, randomization
draws and info terms of ``num_envs`` copies of the single env, so that::

    gym.make_vec("cj_envs/HelicalReach-v0", num_envs=1024)              # native, batched
    gym.make_vec("cj_envs/HelicalReach-v0", num_envs=8, vectorization_mode="sync")

give the same trajectories for the same seeds and actions (tests/test_vector_envs.py checks it
for every ID, with episodes ending at different times).

What this base owns (the same for every system):

* construction: ``num_envs``, ``max_episode_steps`` (``gym.make_vec`` passes the registered one),
  ``autoreset_mode`` and the single env's ``**kwargs``. A *template* single env is built from the
  kwargs once: it validates them (the same errors as ``gym.make``), gives the spaces, the nominal
  params and the randomizer, so the vector env never re-implements them;
* seeding as :class:`~gymnasium.vector.SyncVectorEnv` does it: ``reset(seed=s)`` seeds env ``i``
  with ``s + i`` (or with ``seed[i]`` from a list), each env owns its generator
  (``self.rngs[i]``) and draws its randomization, target and initial state from it in the order
  the single env does;
* the time limit (truncation after ``max_episode_steps`` steps, as ``TimeLimit``);
* autoreset: ``"next_step"`` (default, like Gymnasium's own vector envs and CartPole's) — the
  step after an episode ends resets that env, ignores its action and returns reward 0,
  ``terminated = truncated = False`` and the reset info; or ``"same_step"`` — the env is reset in
  the step that ends its episode, ``info["final_obs"]`` / ``info["final_info"]`` hold the last
  observation and info (``_final_obs`` marks which envs); ``metadata["autoreset_mode"]`` says
  which one an instance uses;
* ``options["reset_mask"]`` to reset only some envs (Gymnasium ≥ 1.0);
* action checks (shape ``(num_envs, *single shape)``, finite) and the info dict in Gymnasium's
  vector format: every key with a boolean mask ``_key`` saying which envs have it.

A system's vector env implements three hooks, batched over the envs they are given:

* ``_reset_envs(idx, options) -> (obs_rows, infos)``: reset the envs ``idx`` (an int array),
  drawing from ``self.rngs[i]``; ``obs_rows`` are their observations (``(len(idx), …)`` or, for a
  Dict space, a dict of such arrays); ``infos`` either a list of per-env reset info dicts, or
  (cheaper when many envs reset at once) one dict of columns with a leading ``len(idx)`` axis:
  an array, a list of per-env values (e.g. the randomization draws, dicts with the same keys, or
  strings), or a nested dict of columns;
* ``_step_envs(actions, active) -> (obs, reward, terminated, infos)``: one control step of every
  env; ``actions`` are the checked actions ``(num_envs, …)``; envs where ``active`` is False are
  about to be reset (next-step autoreset): their result is discarded, and they must not draw from
  their generators; ``infos`` is a dict of arrays with a leading ``num_envs`` axis;
* optionally ``_setup()``, called at the end of ``__init__`` (allocate batched state).

Memory: a batched step makes numpy temporaries of hundreds of kB each (thousands of envs ×
a few float64); glibc's allocator returns the top of its heap to the system when more than
its trim threshold is free, so every step faults the same pages in again (~10 % of a helical
step at N = 4096). A vector env of at least :data:`HEAP_PAD_MIN_ENVS` envs therefore asks
glibc, once per process, to keep :data:`HEAP_PAD_BYTES` of padding at the heap top
(``mallopt(M_TOP_PAD)``; elsewhere than glibc nothing happens). ``CJ_ENVS_HEAP_PAD=0`` in the
environment turns that off.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from cj_envs.envs.base import CJEnv

__all__ = ["CJVectorEnv", "stack_rows", "HEAP_PAD_BYTES", "HEAP_PAD_MIN_ENVS"]

#: bytes of heap-top padding glibc is asked to keep (module docstring, "Memory")
HEAP_PAD_BYTES = 64 << 20
#: vector envs this large ask for it
HEAP_PAD_MIN_ENVS = 256
_M_TOP_PAD = -2  # glibc's mallopt parameter number
_heap_padded = False


def _pad_heap() -> bool:
    """``mallopt(M_TOP_PAD, HEAP_PAD_BYTES)`` once per process on glibc (module docstring);
    False where it is not glibc, or ``CJ_ENVS_HEAP_PAD=0``."""
    global _heap_padded
    if _heap_padded:
        return True
    if os.environ.get("CJ_ENVS_HEAP_PAD", "1") == "0" or not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc (musl has no mallopt)
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    _heap_padded = bool(mallopt(_M_TOP_PAD, HEAP_PAD_BYTES))
    return _heap_padded

_MODES = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP}


def _as_mode(mode: str | AutoresetMode) -> AutoresetMode:
    if isinstance(mode, AutoresetMode):
        if mode not in _MODES.values():
            raise ValueError(f"autoreset_mode {mode} is not supported; use 'next_step' or 'same_step'")
        return mode
    if isinstance(mode, str) and mode.lower() in _MODES:
        return _MODES[mode.lower()]
    raise ValueError(f"autoreset_mode must be 'next_step' or 'same_step', got {mode!r}")


def _column(values: Any) -> np.ndarray:
    """Per-env values as one array, typed as Gymnasium's ``_add_info`` types them (numbers and
    bools by their type, arrays stacked, anything else an object array)."""
    if isinstance(values, np.ndarray):
        return values
    values = list(values)
    if values and all(isinstance(v, np.ndarray) for v in values):
        return np.stack(values)
    if values and all(isinstance(v, (bool, np.bool_)) for v in values):
        return np.asarray(values, dtype=bool)
    if values and all(isinstance(v, (int, float, np.number)) and not isinstance(v, (bool, np.bool_)) for v in values):
        return np.asarray(values)
    col = np.empty(len(values), dtype=object)
    for j, v in enumerate(values):  # element-wise: tuples and lists stay single entries
        col[j] = v
    return col


def stack_rows(rows: Sequence[Any]) -> Any:
    """Stack per-env observations (arrays, or dicts of arrays for Dict spaces) along a new axis 0."""
    if isinstance(rows[0], Mapping):
        return {k: np.stack([r[k] for r in rows]) for k in rows[0]}
    return np.stack(rows)


class CJVectorEnv(VectorEnv):
    """Batched copies of one cj_envs env (see the module docstring); not registered itself."""

    #: the single env this vector env batches
    single_env_class: ClassVar[type[CJEnv]]
    metadata: ClassVar[dict[str, Any]] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        *,
        max_episode_steps: int | None = None,
        autoreset_mode: str | AutoresetMode = "next_step",
        render_mode: str | None = None,
        **env_kwargs: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool)
            or not isinstance(max_episode_steps, (int, np.integer))
            or max_episode_steps < 1
        ):
            raise ValueError(f"max_episode_steps must be None or an integer >= 1, got {max_episode_steps!r}")
        if render_mode is not None:
            raise ValueError(
                f"render_mode={render_mode!r}: the vector envs do not render; render a single env "
                "(gym.make(..., render_mode='rgb_array')) or use vectorization_mode='sync'"
            )
        self.num_envs = int(num_envs)
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.autoreset_mode = _as_mode(autoreset_mode)
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode}
        self.render_mode = None
        self.env_kwargs = dict(env_kwargs)
        #: a single env made from the same kwargs: validation, spaces, nominal params, randomizer
        self.template: CJEnv = self.single_env_class(**env_kwargs)
        self.single_observation_space = self.template.observation_space
        self.single_action_space = self.template.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        #: one generator per env (seeded at reset like the single env's ``np_random``)
        self.rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._elapsed = np.zeros(self.num_envs, dtype=np.int64)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._has_reset = False
        self._obs: Any = None
        if self.num_envs >= HEAP_PAD_MIN_ENVS:
            _pad_heap()
        self._setup()

    # --- hooks ------------------------------------------------------------------------------
    def _setup(self) -> None:
        """Allocate batched state (called once at the end of ``__init__``)."""

    def _reset_envs(self, idx: np.ndarray, options: dict[str, Any]) -> tuple[Any, list[dict[str, Any]]]:
        raise NotImplementedError

    def _step_envs(self, actions: np.ndarray, active: np.ndarray) -> tuple[Any, np.ndarray, np.ndarray, dict]:
        raise NotImplementedError

    # --- helpers for subclasses -----------------------------------------------------------------
    @property
    def randomizer(self):
        return self.template.randomizer

    def draw_params(self, i: int) -> tuple[Any, dict[str, Any]]:
        """The params of env ``i``'s new episode and the draw (``info["randomized"]``), drawn from
        its generator exactly as :meth:`CJEnv._begin_episode` does in the single env."""
        if not self.randomizer.active:
            return self.template.nominal_params, {}
        return self.randomizer.sample(self.rngs[i])

    # --- Gymnasium API ----------------------------------------------------------------------
    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None):
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed: a list of seeds must have num_envs={self.num_envs} entries, got {len(seeds)}")
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            idx = np.arange(self.num_envs)
        else:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},)")
            if not mask.any():
                raise ValueError("options['reset_mask'] must have at least one True entry")
            if not self._has_reset and not mask.all():
                raise ValueError("the first reset must reset every env (no reset_mask, or an all-True one)")
            idx = np.flatnonzero(mask)
        for i in idx:
            if seeds[i] is not None or self.rngs[i] is None:
                self.rngs[i], _ = seeding.np_random(seeds[i])
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(seeds[0])
        rows, env_infos = self._reset_envs(idx, options)
        if self._obs is None:
            self._obs = self._empty_obs(rows)
        self._write(self._obs, idx, rows)
        self._elapsed[idx] = 0
        self._autoreset[idx] = False
        self._has_reset = True
        return self._copy_obs(), self._merge_reset_infos({}, idx, env_infos)

    def step(self, actions: Any):
        if not self._has_reset:
            raise RuntimeError("call reset() before step()")
        actions = self._check_actions(actions)
        n = self.num_envs
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            pending = self._autoreset.copy()
            active = ~pending
            obs, reward, terminated, step_infos = self._step_envs(actions, active)
            reward = np.where(active, np.asarray(reward, dtype=np.float64), 0.0)
            terminated = np.asarray(terminated, dtype=bool) & active
            self._elapsed += active  # (bools add as 0 and 1; a masked increment costs a gather)
            truncated = self._truncations(active) & ~terminated
            infos = self._masked(step_infos, active)
            self._write(self._obs, slice(None), obs)
            if pending.any():
                idx = np.flatnonzero(pending)
                rows, env_infos = self._reset_envs(idx, {})
                self._write(self._obs, idx, rows)
                self._elapsed[idx] = 0
                infos = self._merge_reset_infos(infos, idx, env_infos)
            self._autoreset = terminated | truncated
            return self._copy_obs(), reward, terminated, truncated, infos
        # same step
        active = np.ones(n, dtype=bool)
        obs, reward, terminated, step_infos = self._step_envs(actions, active)
        reward = np.asarray(reward, dtype=np.float64).copy()
        terminated = np.asarray(terminated, dtype=bool).copy()
        self._elapsed += 1
        truncated = self._truncations(active) & ~terminated
        done = terminated | truncated
        self._write(self._obs, slice(None), obs)
        infos = self._masked(step_infos, ~done)
        if done.any():
            idx = np.flatnonzero(done)
            final_obs = np.full(n, None, dtype=object)
            for i in idx:
                final_obs[i] = self._row(self._obs, i)
            infos["final_obs"], infos["_final_obs"] = final_obs, done.copy()
            infos["final_info"], infos["_final_info"] = self._masked(step_infos, done), done.copy()
            rows, env_infos = self._reset_envs(idx, {})
            self._write(self._obs, idx, rows)
            self._elapsed[idx] = 0
            infos = self._merge_reset_infos(infos, idx, env_infos)
        return self._copy_obs(), reward, terminated, truncated, infos

    def close_extras(self, **kwargs: Any) -> None:
        self.template.close()

    # --- internals --------------------------------------------------------------------------
    def _truncations(self, active: np.ndarray) -> np.ndarray:
        if self.max_episode_steps is None:
            return np.zeros(self.num_envs, dtype=bool)
        return active & (self._elapsed >= self.max_episode_steps)

    def _check_actions(self, actions: Any) -> np.ndarray:
        space = self.single_action_space
        shape = (self.num_envs, *space.shape)
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"actions must be numeric with shape {shape}, got {type(actions).__name__}") from exc
        if a.shape != shape:  # no silent reshape: (2, 3) for (3, 2) is a bug in the caller
            raise ValueError(f"actions must have shape {shape} (num_envs, action), got {a.shape}")
        if not np.all(np.isfinite(a)):
            bad = np.flatnonzero(~np.all(np.isfinite(a.reshape(self.num_envs, -1)), axis=1))
            raise ValueError(f"actions must be finite; envs {bad.tolist()} are not")
        if isinstance(space, spaces.MultiDiscrete):  # integers within nvec, checked on the array that is used
            ok = (a == np.round(a)) & (a >= space.start) & (a < space.start + space.nvec)
            if not ok.all():
                bad = np.flatnonzero(~np.all(ok.reshape(self.num_envs, -1), axis=1))
                raise ValueError(f"actions of envs {bad.tolist()} are not integers within the MultiDiscrete "
                                 f"bounds {space.nvec.tolist()}")
            return a.astype(space.dtype)
        return a

    def _masked(self, step_infos: Mapping[str, Any], mask: np.ndarray) -> dict[str, Any]:
        """The step infos in Gymnasium's vector format: each value copied (a hook may hand out
        its own buffers), each key with its own copy of ``mask``. Run at every step, so the
        common types are tested first (an ``isinstance`` against the ``Mapping`` ABC costs more
        than copying a small array)."""
        out: dict[str, Any] = {}
        for key, value in step_infos.items():
            if type(value) is np.ndarray:
                out[key] = value.copy()
            elif isinstance(value, Mapping):
                out[key] = self._masked(value, mask)
            else:
                out[key] = np.array(value, copy=True)
            out["_" + key] = mask.copy()
        return out

    def _merge_reset_infos(self, infos: dict[str, Any], idx: np.ndarray, env_infos: Any) -> dict[str, Any]:
        """Put the reset infos of envs ``idx`` (a list of dicts, or a dict of columns) into ``infos``."""
        if isinstance(env_infos, Mapping):
            return self._merge_columns(infos, idx, env_infos)
        if len(env_infos) != len(idx):
            raise RuntimeError(f"{type(self).__name__}._reset_envs gave {len(env_infos)} infos for {len(idx)} envs")
        for i, info in zip(idx, env_infos, strict=True):
            infos = self._add_info(infos, info, int(i))
        return infos

    def _merge_columns(self, infos: dict[str, Any], idx: np.ndarray, columns: Mapping[str, Any]) -> dict[str, Any]:
        n = len(idx)
        for key, value in columns.items():
            if type(value) is np.ndarray:  # the common case first: a column of numbers or flags
                target = infos.get(key)
                if (type(target) is np.ndarray and target.shape[1:] == value.shape[1:] and len(value) == n
                        and target.dtype == value.dtype):
                    target[idx] = value
                    infos["_" + key] = self._mask(infos, key, idx)
                    continue
            if isinstance(value, list) and value and all(isinstance(v, Mapping) for v in value):
                keys = value[0].keys()
                if all(v.keys() == keys for v in value):
                    value = {k: [v[k] for v in value] for k in keys}
                else:  # rows with different keys: one env at a time, as SyncVectorEnv does
                    sub = infos.get(key, {})
                    for i, v in zip(idx, value, strict=True):
                        sub = self._add_info(sub, dict(v), int(i))
                    infos[key] = sub
                    infos[f"_{key}"] = self._mask(infos, key, idx)
                    continue
            if isinstance(value, Mapping):
                infos[key] = self._merge_columns(infos.get(key, {}), idx, value)
            else:
                col = _column(value)
                if len(col) != n:
                    raise RuntimeError(f"reset info {key!r} has {len(col)} rows for {n} envs")
                target = infos.get(key)
                if not isinstance(target, np.ndarray) or target.shape[1:] != col.shape[1:]:
                    target = (np.full(self.num_envs, None, dtype=object) if col.dtype == object
                              else np.zeros((self.num_envs, *col.shape[1:]), dtype=col.dtype))
                    old = infos.get(key)
                    if isinstance(old, np.ndarray) and old.shape[1:] == target.shape[1:]:
                        target[:] = old
                target[idx] = col
                infos[key] = target
            infos[f"_{key}"] = self._mask(infos, key, idx)
        return infos

    def _mask(self, infos: Mapping[str, Any], key: str, idx: np.ndarray) -> np.ndarray:
        mask = infos.get(f"_{key}")
        mask = np.zeros(self.num_envs, dtype=bool) if mask is None else mask.copy()
        mask[idx] = True
        return mask

    def _copy_obs(self) -> Any:
        if isinstance(self._obs, dict):
            return {k: v.copy() for k, v in self._obs.items()}
        return self._obs.copy()

    def _empty_obs(self, rows: Any) -> Any:
        if isinstance(rows, Mapping):
            return {k: np.zeros((self.num_envs, *np.asarray(v).shape[1:]), dtype=np.asarray(v).dtype)
                    for k, v in rows.items()}
        rows = np.asarray(rows)
        return np.zeros((self.num_envs, *rows.shape[1:]), dtype=rows.dtype)

    @staticmethod
    def _write(buffer: Any, idx: np.ndarray | slice, rows: Any) -> None:
        if isinstance(buffer, dict):
            for k in buffer:
                buffer[k][idx] = rows[k]
        else:
            buffer[idx] = rows

    @staticmethod
    def _row(buffer: Any, i: int) -> Any:
        if isinstance(buffer, dict):
            return {k: v[i].copy() for k, v in buffer.items()}
        return buffer[i].copy()

    def __repr__(self) -> str:
        return f"{type(self).__name__}(num_envs={self.num_envs}, autoreset_mode={self.autoreset_mode.value})"

