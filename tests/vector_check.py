"""Shared checks of a native vector env against ``SyncVectorEnv`` of the single env.

``assert_matches_sync(env_id, ...)`` runs both on the same seeds and actions, resets some envs
part-way through with ``options["reset_mask"]`` (so episodes end at different steps, as they do
when some envs terminate early), and compares observations, rewards, terminations, truncations
and the info keys both report, in the autoreset mode given.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

import cj_envs  # noqa: F401  (registers the IDs)

OBS_TOL = dict(rtol=1e-6, atol=1e-6)
REWARD_TOL = dict(rtol=1e-7, atol=1e-7)


def _compare_obs(a: Any, b: Any, where: str) -> None:
    if isinstance(a, Mapping):
        assert set(a) == set(b), where
        for k in a:
            _compare_obs(a[k], b[k], f"{where}[{k!r}]")
        return
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape, f"{where}: shapes {a.shape} vs {b.shape}"
    np.testing.assert_allclose(a, b, **OBS_TOL, err_msg=where)


def _compare_infos(native: Mapping, sync: Mapping, where: str, keys: set[str] | None) -> None:
    for key, value in sync.items():
        if key.startswith("_") or (keys is not None and key not in keys):
            continue
        if key == "final_obs":
            mask = sync["_final_obs"]
            np.testing.assert_array_equal(native["_final_obs"], mask, err_msg=f"{where}: _final_obs")
            for i in np.flatnonzero(mask):
                _compare_obs(native["final_obs"][i], value[i], f"{where}: final_obs[{i}]")
            continue
        assert key in native, f"{where}: info key {key!r} missing from the native vector env"
        mask = sync[f"_{key}"]
        np.testing.assert_array_equal(native[f"_{key}"], mask, err_msg=f"{where}: mask _{key}")
        if isinstance(value, Mapping):
            _compare_infos(native[key], value, f"{where}[{key!r}]", None)
            continue
        nv, sv = np.asarray(native[key])[mask], np.asarray(value)[mask]
        if sv.dtype == object or nv.dtype == object:
            for i, (x, y) in enumerate(zip(nv, sv, strict=True)):
                if isinstance(y, Mapping):
                    assert set(x) == set(y), f"{where}: info {key!r}[{i}] keys"
                    for k in y:
                        np.testing.assert_allclose(x[k], y[k], **OBS_TOL, err_msg=f"{where}: {key}[{i}][{k}]")
                elif isinstance(y, (str, bytes)) or y is None:
                    assert x == y, f"{where}: info {key!r}[{i}]: {x!r} != {y!r}"
                else:
                    np.testing.assert_allclose(np.asarray(x, float), np.asarray(y, float), **OBS_TOL,
                                               err_msg=f"{where}: info {key!r}[{i}]")
        elif np.issubdtype(sv.dtype, np.number) or sv.dtype == bool:
            np.testing.assert_allclose(nv.astype(float), sv.astype(float), **OBS_TOL, err_msg=f"{where}: info {key!r}")
        else:
            assert list(nv) == list(sv), f"{where}: info {key!r}"


def assert_matches_sync(
    env_id: str,
    *,
    num_envs: int = 4,
    steps: int = 60,
    seed: int = 7,
    autoreset_mode: str = "next_step",
    reset_some_at: int | None = 5,
    info_keys: set[str] | None = None,
    action_seed: int = 123,
    **kwargs: Any,
) -> None:
    """Native vector env == SyncVectorEnv of the single env, step by step (see module doc).

    ``info_keys``: the info keys to compare (default: every key the sync env reports).
    """
    mode = gym.vector.AutoresetMode.NEXT_STEP if autoreset_mode == "next_step" else gym.vector.AutoresetMode.SAME_STEP
    native = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                          autoreset_mode=autoreset_mode, **kwargs)
    sync = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": mode}, **kwargs)
    try:
        assert native.single_observation_space == sync.single_observation_space
        assert native.single_action_space == sync.single_action_space
        assert native.metadata["autoreset_mode"] == mode
        o1, i1 = native.reset(seed=seed)
        o2, i2 = sync.reset(seed=seed)
        _compare_obs(o1, o2, "reset obs")
        _compare_infos(i1, i2, "reset info", info_keys)
        action_space = sync.action_space
        action_space.seed(action_seed)
        ends = 0
        for t in range(steps):
            if reset_some_at is not None and t == reset_some_at:
                mask = np.zeros(num_envs, dtype=bool)
                mask[::2] = True
                o1, i1 = native.reset(options={"reset_mask": mask})
                o2, i2 = sync.reset(options={"reset_mask": mask.copy()})
                _compare_obs(o1, o2, f"masked reset at step {t}")
                _compare_infos(i1, i2, f"masked reset info at step {t}", info_keys)
            a = action_space.sample()
            o1, r1, te1, tr1, i1 = native.step(a.copy())
            o2, r2, te2, tr2, i2 = sync.step(a.copy())
            where = f"step {t}"
            np.testing.assert_array_equal(te1, te2, err_msg=f"{where}: terminated")
            np.testing.assert_array_equal(tr1, tr2, err_msg=f"{where}: truncated")
            _compare_obs(o1, o2, f"{where}: obs")
            np.testing.assert_allclose(r1, r2, **REWARD_TOL, err_msg=f"{where}: reward")
            _compare_infos(i1, i2, f"{where}: info", info_keys)
            ends += int(np.sum(te2 | tr2))
        assert ends > 0 or steps < 10, "no episode ended: lengthen the check"
    finally:
        native.close()
        sync.close()
