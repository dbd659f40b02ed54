"""CJVectorEnv's heap padding (cj_envs.envs.vector, "Memory"): asked once, for large batches only,
and CJ_ENVS_HEAP_PAD=0 turns it off."""

from __future__ import annotations

import subprocess
import sys

import pytest

_PROBE = """
import gymnasium as gym, cj_envs
from cj_envs.envs import vector
gym.register_envs(cj_envs)
gym.make_vec("cj_envs/HelicalReach-v0", num_envs=8)
small = vector._heap_padded
gym.make_vec("cj_envs/HelicalReach-v0", num_envs=vector.HEAP_PAD_MIN_ENVS)
print(small, vector._heap_padded)
"""


def _probe(env: dict[str, str]) -> str:
    import os

    out = subprocess.run([sys.executable, "-c", _PROBE], env={**os.environ, **env}, capture_output=True, text=True,
                         timeout=120, check=True)
    return out.stdout.split()[-2:]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="mallopt(M_TOP_PAD) is glibc's (Linux)")
def test_large_vector_envs_pad_the_heap_once_and_the_switch_turns_it_off():
    import ctypes.util

    if "musl" in (ctypes.util.find_library("c") or ""):
        pytest.skip("not glibc")
    assert _probe({}) == ["False", "True"]  # a small batch leaves the allocator alone
    assert _probe({"CJ_ENVS_HEAP_PAD": "0"}) == ["False", "False"]
