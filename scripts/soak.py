"""Soak test: many wild steps per env ID and backend, counting what goes wrong.

Every registered ID on every backend of its system is stepped under the ``wide`` randomization
preset (or none, where an env has no such preset) with actions drawn per step from three kinds:
uniform inside the action space, at its bounds (each entry at its low or its high) and beyond
them (each entry at ±5 × the half-range around the centre: envs are meant to clip these). Then
the corners of every preset (the points :class:`cj_envs.randomization.Randomizer` checks when an
env is made: each range's centre, each key at its low and high, their combinations) are stepped
as fixed params. The table counts, per row:

* ``steps`` taken and ``episodes`` begun;
* ``NaN``: steps whose observation or reward is not finite;
* ``exceptions`` raised by ``reset`` or ``step`` (the env is reset after one), with the first
  message of each type below the table;
* ``solver failures``: steps with ``info["solver_failed"]`` (envs that report it);
* ``flags``: the other safety events an env declares (``safety_flags``: yield, tendon
  saturation …) and any boolean ``info`` key about clipping, counted per key.

Usage::

    python scripts/soak.py                      # 10^5 wide steps per ID and backend (long)
    python scripts/soak.py --steps 2000 --corner-steps 100 --env cj_envs/HelicalReach-v0
    python scripts/soak.py --json soak.json

Exit status 1 when any step gave a NaN or an exception, else 0. A short seeded version of the
wide run (:func:`wild_steps`) is part of the test suite (``tests/test_reliability.py``).
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import time
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

import cj_envs

#: the action kinds drawn per step (see the module docstring)
ACTION_KINDS = ("inside", "bound", "beyond")
BEYOND_SCALE = 5.0
#: counted in columns of their own
_NOT_FLAGS = {"solver_failed"}


def _finite(x: Any) -> bool:
    if isinstance(x, Mapping):
        return all(_finite(v) for v in x.values())
    if isinstance(x, (tuple, list)):
        return all(_finite(v) for v in x)
    arr = np.asarray(x)
    return not np.issubdtype(arr.dtype, np.number) or bool(np.all(np.isfinite(arr)))


def _wild_action(space: gym.Space, kind: str, rng: np.random.Generator) -> Any:
    """One action of ``kind``; spaces other than Box (MultiDiscrete, Discrete) are sampled inside."""
    if not isinstance(space, gym.spaces.Box):
        return space.sample()
    low, high = space.low.astype(float), space.high.astype(float)
    if kind == "inside":
        a = rng.uniform(low, high)
    elif kind == "bound":
        a = np.where(rng.random(space.shape) < 0.5, low, high)
    else:
        centre, half = 0.5 * (low + high), 0.5 * (high - low)
        a = centre + BEYOND_SCALE * half * rng.choice([-1.0, 1.0], size=space.shape)
    return a.astype(space.dtype)


def _flag_counts(info: Mapping[str, Any], flags: Sequence[str], counts: collections.Counter) -> None:
    for key, value in info.items():
        if key in _NOT_FLAGS or not (key in flags or "clip" in key):
            continue
        if isinstance(value, (bool, np.bool_)) and value:
            counts[key] += 1


def wild_steps(
    env_id: str,
    *,
    steps: int,
    seed: int = 0,
    backend: str | None = None,
    randomization: Any = "wide",
    kinds: Sequence[str] = ACTION_KINDS,
    env_kwargs: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """``steps`` steps of ``env_id`` with actions of ``kinds`` drawn per step; the counts of the table.

    Seeded: the same arguments give the same actions, resets and counts."""
    kwargs = dict(env_kwargs or {})
    if backend is not None:
        kwargs["backend"] = backend
    if randomization is not None:
        kwargs["randomization"] = randomization
    env = gym.make(env_id, **kwargs)
    flags = tuple(getattr(env.unwrapped, "safety_flags", ()))
    rng = np.random.default_rng(seed)
    env.action_space.seed(seed)
    out: dict[str, Any] = {"steps": 0, "episodes": 0, "nan": 0, "exceptions": 0, "solver_failures": 0,
                           "flags": collections.Counter(), "errors": {}, "kinds": collections.Counter()}

    def record(exc: BaseException) -> None:
        out["exceptions"] += 1
        out["errors"].setdefault(type(exc).__name__, str(exc).splitlines()[0][:200] if str(exc) else "")

    def reset() -> bool:
        try:
            obs, _ = env.reset(seed=int(rng.integers(2**31)))
        except Exception as exc:  # noqa: BLE001 - counting every failure is the point
            record(exc)
            return False
        out["episodes"] += 1
        if not _finite(obs):
            out["nan"] += 1
        return True

    try:
        if not reset():
            return out
        while out["steps"] < steps:
            kind = kinds[int(rng.integers(len(kinds)))]
            out["kinds"][kind] += 1
            action = _wild_action(env.action_space, kind, rng)
            out["steps"] += 1
            try:
                obs, reward, terminated, truncated, info = env.step(action)
            except Exception as exc:  # noqa: BLE001
                record(exc)
                if not reset():
                    break
                continue
            if not (_finite(obs) and np.isfinite(reward)):
                out["nan"] += 1
            if bool(info.get("solver_failed", False)):
                out["solver_failures"] += 1
            _flag_counts(info, flags, out["flags"])
            if terminated or truncated:
                if not reset():
                    break
    finally:
        env.close()
    return out


def preset_corners(env_id: str, backend: str | None = None) -> dict[str, list[dict[str, Any]]]:
    """Per preset, the specs of constants that put the env's params at each corner of the preset's
    support (the points the Randomizer checks when the env is made)."""
    from cj_envs.randomization import preset_names

    out = {}
    for preset in preset_names(env_id):
        kwargs = {"randomization": preset, **({"backend": backend} if backend else {})}
        env = gym.make(env_id, **kwargs)
        randomizer = env.unwrapped.randomizer
        env.close()
        if not randomizer.active:
            continue
        specs = []
        for _, _, draws in randomizer._corners():
            specs.append({name: {"dist": "constant", "value": v,
                                 **({"relative": True} if randomizer.spec[name].get("relative") else {})}
                          for name, v in draws.items()})
        out[preset] = specs
    return out


def _merge(total: dict[str, Any], part: dict[str, Any]) -> None:
    for key in ("steps", "episodes", "nan", "exceptions", "solver_failures"):
        total[key] += part[key]
    total["flags"].update(part["flags"])
    total["kinds"].update(part["kinds"])
    for k, v in part["errors"].items():
        total["errors"].setdefault(k, v)


def soak(env_ids: Sequence[str], *, steps: int, corner_steps: int, seed: int, backends: Sequence[str] | None,
         log: Any = None) -> list[dict[str, Any]]:
    from cj_envs.backends import available_backends
    from cj_envs.randomization import preset_names
    from cj_envs.registration import env_class

    rows = []
    for env_id in env_ids:
        names = list(backends) if backends else available_backends(env_class(env_id).system)
        for backend in names:
            settings: list[tuple[str, list[Any], int]] = []
            wide = "wide" if "wide" in preset_names(env_id) else None
            settings.append((wide or "nominal", [wide], steps))
            for preset, specs in preset_corners(env_id, backend).items():
                settings.append((f"corners of {preset} ({len(specs)})", specs, corner_steps))
            for label, randomizations, n in settings:
                t0 = time.perf_counter()
                total = {"steps": 0, "episodes": 0, "nan": 0, "exceptions": 0, "solver_failures": 0,
                         "flags": collections.Counter(), "errors": {}, "kinds": collections.Counter()}
                for i, rand in enumerate(randomizations):
                    _merge(total, wild_steps(env_id, steps=n, seed=seed + i, backend=backend, randomization=rand))
                row = {"env_id": env_id, "backend": backend, "setting": label, **total,
                       "seconds": time.perf_counter() - t0}
                rows.append(row)
                if log:
                    log(f"{env_id} [{backend}] {label}: {total['steps']} steps, {total['nan']} NaN, "
                        f"{total['exceptions']} exceptions ({row['seconds']:.1f} s)")
    return rows


def to_markdown(rows: Sequence[dict[str, Any]]) -> str:
    lines = ["| env | backend | setting | steps | episodes | NaN | exceptions | solver failures | flags |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        flags = ", ".join(f"{k} {v}" for k, v in sorted(r["flags"].items())) or "–"
        lines.append(f"| {r['env_id']} | {r['backend']} | {r['setting']} | {r['steps']} | {r['episodes']} | "
                     f"{r['nan']} | {r['exceptions']} | {r['solver_failures']} | {flags} |")
    errors = [(r["env_id"], r["backend"], r["setting"], k, v) for r in rows for k, v in r["errors"].items()]
    if errors:
        lines.append("\nfirst exception of each type:")
        lines += [f"- {e} [{b}] {s}: {k}: {v}" for e, b, s, k, v in errors]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", action="append", default=None, help="an env ID (repeatable; default: every ID)")
    p.add_argument("--backend", action="append", default=None, help="a backend (repeatable; default: all)")
    p.add_argument("--steps", type=int, default=100_000, help="wide steps per ID and backend (default 10^5)")
    p.add_argument("--corner-steps", type=int, default=2_000, help="steps per preset corner (default 2000)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", default=None, help="write the rows as JSON here")
    p.add_argument("--silent", action="store_true", help="no progress lines on stderr")
    args = p.parse_args(argv)
    if args.steps < 1 or args.corner_steps < 0:
        p.error("--steps must be >= 1 and --corner-steps >= 0")
    ids = args.env or list(cj_envs.ENV_IDS)
    unknown = [e for e in ids if e not in cj_envs.ENV_IDS]
    if unknown:
        p.error(f"not cj_envs IDs: {unknown}")
    log = None if args.silent else (lambda msg: print(f"  {msg}", file=sys.stderr, flush=True))
    rows = soak(ids, steps=args.steps, corner_steps=args.corner_steps, seed=args.seed, backends=args.backend,
                log=log)
    print(to_markdown(rows))
    if args.json:
        with open(args.json, "w") as f:
            json.dump([{**r, "flags": dict(r["flags"]), "kinds": dict(r["kinds"])} for r in rows], f, indent=2)
    return 1 if any(r["nan"] or r["exceptions"] for r in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
