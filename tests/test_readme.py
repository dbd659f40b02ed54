"""Every command in the README's code blocks runs, from a directory that is not the repository.

The fenced ``bash`` and ``python`` blocks are extracted; each shell command must match one of the
:data:`RULES` (a command with no rule fails :func:`test_every_readme_command_has_a_rule`, so a new
command cannot be added untested). A rule either runs the command — in order, in one temporary
directory, with tiny budgets: ``--n-timesteps`` and rl_zoo3's ``-n`` made small, ``--episodes 1``
added — or says why it is not run here (installs, the suite itself).
"""

from __future__ import annotations

import importlib.util
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
HAS_ZOO = importlib.util.find_spec("rl_zoo3") is not None
TINY_STEPS = "2048"  # one rollout of the configs' PPO entries (4 envs x 512 or 500 steps), a few SAC steps

#: command prefix → "run" or "skip: <why>" (first match wins)
RULES: list[tuple[tuple[str, ...], str]] = [
    (("make", "demo"), "run"),  # as the `cj-envs demo` its target runs (checked against the Makefile)
    (("make", "test"), "skip: runs the suite this test is part of"),
    (("make", "test-slow"), "skip: the long training runs, deselected by design"),
    (("make", "lint"), "skip: ruff, run by CI beside the suite"),
    (("python3", "-m", "venv"), "skip: an install (what `make setup` does)"),
    (("pip", "install"), "skip: an install (what `make setup` does)"),
    ((".", ".venv/bin/activate"), "skip: activates the venv of that install"),
    (("export",), "run"),
    (("cj-envs", "enjoy"), "run"),  # a short episode: --max-steps made small (see _tiny)
    (("cj-envs", "bench", "--training"), "skip: the full benchmark (~20 min; its --quick form runs)"),
    (("cj-envs",), "run"),
    (("python", "-m", "rl_zoo3.train"), "run"),
    (("python", "-m", "rl_zoo3.enjoy"), "run"),
]


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"^```{lang}\n(.*?)^```", README.read_text(), flags=re.S | re.M)


def _commands() -> list[list[str]]:
    """The shell commands of the bash blocks as argument lists (continuations joined, comments and
    ``&&`` chains split)."""
    out = []
    for block in _blocks("bash"):
        for line in block.replace("\\\n", " ").replace("<run dir>", "<RUN_DIR>").splitlines():
            tokens = shlex.split(line, comments=True)
            while tokens:
                cut = tokens.index("&&") if "&&" in tokens else len(tokens)
                out.append(tokens[:cut])
                tokens = tokens[cut + 1:]
    return out


def _rule(cmd: list[str]) -> str | None:
    for prefix, action in RULES:
        if tuple(cmd[: len(prefix)]) == prefix:
            return action
    return None


def test_every_readme_command_has_a_rule():
    cmds = _commands()
    assert len(cmds) >= 15, "the README's commands were not found"
    missing = [" ".join(c) for c in cmds if _rule(c) is None]
    assert not missing, f"README commands with no rule in tests/test_readme.py (add one): {missing}"
    makefile = (README.parent / "Makefile").read_text()
    assert re.search(r"^demo: setup\n\tMPLBACKEND=Agg \$\(BIN\)/cj-envs demo\n", makefile, flags=re.M), \
        "the rule for `make demo` runs `cj-envs demo`: update it with the Makefile"


def _set(cmd: list[str], flag: str, value: str) -> list[str]:
    if flag in cmd:
        i = cmd.index(flag)
        return [*cmd[: i + 1], value, *cmd[i + 2:]]
    return [*cmd, flag, value]


def _tiny(cmd: list[str], cwd: Path) -> list[str]:
    """The command as this test runs it: our interpreter, small budgets, the newest run for <run dir>."""
    runs = sorted((cwd / "runs").glob("*__*"), key=lambda p: p.stat().st_mtime) if (cwd / "runs").is_dir() else []
    if any("<RUN_DIR>" in a for a in cmd):
        assert runs, f"{cmd} needs a run, and no README command before it made one"
        cmd = [a.replace("runs/<RUN_DIR>", str(runs[-1].relative_to(cwd))) for a in cmd]
    if cmd[:2] == ["make", "demo"]:
        return [sys.executable, "-m", "cj_envs", "demo", "--n-timesteps", TINY_STEPS, "--episodes", "1"]
    if cmd[0] == "cj-envs":
        verb = cmd[1]
        cmd = [sys.executable, "-m", "cj_envs", *cmd[1:]]
        if verb == "train":
            cmd = _set(cmd, "--n-timesteps", TINY_STEPS)
        if verb == "evaluate" or "--evaluate" in cmd:
            cmd = _set(cmd, "--episodes", "1")
        if verb == "enjoy":
            cmd = _set(_set(cmd, "--episodes", "1"), "--max-steps", "20")
        return cmd
    if cmd[:2] == ["python", "-m"]:  # rl_zoo3: its own config paths are relative to the working directory
        from cj_envs.config_files import find_config

        cmd = [sys.executable, *cmd[1:], "--num-threads", "1"]
        if "--conf-file" in cmd:
            cmd = _set(cmd, "--conf-file", str(find_config(cmd[cmd.index("--conf-file") + 1]).resolve()))
        return _set(cmd, "-n", TINY_STEPS if cmd[2] == "rl_zoo3.train" else "60")
    raise AssertionError(f"no way to run {cmd}")


def test_readme_commands_run_from_another_directory(tmp_path):
    env = {"PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg", "OMP_NUM_THREADS": "1", "HOME": str(tmp_path)}
    ran = []
    for cmd in _commands():
        action = _rule(cmd)
        if action.startswith("skip"):
            continue
        if cmd[0] == "export":
            name, _, value = cmd[1].partition("=")
            env[name] = value
            continue
        if "rl_zoo3" in " ".join(cmd) and not HAS_ZOO:
            continue  # the rl_zoo3 block needs rl_zoo3 (tests/test_zoo_interop.py covers the folder layout)
        if not HAS_ZOO and "logs/ppo" in " ".join(cmd):
            continue
        argv = _tiny(cmd, tmp_path)
        out = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
        assert out.returncode == 0, f"`{' '.join(cmd)}` (run as {argv}) failed:\n{out.stderr[-3000:]}"
        ran.append(" ".join(cmd[:3]))
    assert any("leaderboard" in r for r in ran) and any("demo" in r for r in ran)
    # the README's store is the one written (the export), and no run wrote outside the temp dir
    assert (tmp_path / "runs" / "leaderboard.sqlite").is_file() and not (tmp_path / "results").exists()


@pytest.mark.parametrize("index", range(len(_blocks("python"))))
def test_readme_python_blocks_run(tmp_path, index):
    code = _blocks("python")[index]
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                         env={**os.environ, "MPLBACKEND": "Agg"})
    assert out.returncode == 0, out.stderr[-3000:]
