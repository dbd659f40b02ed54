"""Every registered ID has zoo-format entries for at least two SB3 algorithms, and rl_zoo3 trains them."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys

import pytest

import cj_envs
from cj_envs.config_files import configs_dir, load_yaml
from cj_envs.training import ALGOS

CONFIGS = {p.stem: load_yaml(p) for p in sorted(configs_dir().glob("*.yml")) if p.stem in ALGOS}
ENTRIES = [(algo, env_id) for algo, data in CONFIGS.items() for env_id in data]


@pytest.mark.parametrize("env_id", cj_envs.ENV_IDS)
def test_every_id_has_entries_for_two_algorithms(env_id):
    algos = sorted(a for a, data in CONFIGS.items() if env_id in data)
    assert len(algos) >= 2, f"{env_id} has config entries only for {algos}: add one to configs/<algo>.yml"


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("rl_zoo3") is None, reason="rl_zoo3 is not installed")
@pytest.mark.parametrize(("algo", "env_id"), ENTRIES, ids=[f"{a}:{e}" for a, e in ENTRIES])
def test_rl_zoo3_trains_every_entry(algo, env_id, tmp_path):
    """rl_zoo3's own trainer on each committed entry, a few hundred steps (about 15 s each here)."""
    entry = CONFIGS[algo][env_id]
    small = ["learning_starts:100"] if "learning_starts" in entry else []
    if "n_steps" in entry:
        small += ["n_steps:64", "batch_size:64"] if algo == "ppo" else ["n_steps:8"]
    out = subprocess.run(
        [sys.executable, "-m", "rl_zoo3.train", "--algo", algo, "--env", env_id, "--gym-packages", "cj_envs",
         "--conf-file", str(configs_dir() / f"{algo}.yml"), "-n", "300", "-f", str(tmp_path), "--num-threads", "1",
         "--eval-freq", "-1", "--save-freq", "-1", *(["--hyperparams", *small] if small else [])],
        capture_output=True, text=True, timeout=600, cwd=tmp_path,
        env={**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"},
    )
    assert out.returncode == 0, out.stderr[-3000:]
    zoo_name = env_id.replace("/", "-")
    assert list((tmp_path / algo).glob(f"{zoo_name}_*/{zoo_name}.zip"))
