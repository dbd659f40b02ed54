"""Finding and reading the YAML files of ``configs/`` (installed as ``cj_envs.configs``).

The repository keeps its configs at the top level (``configs/ppo.yml``, ``configs/sac.yml``,
``configs/randomization/<EnvName>.yml``, ``configs/shaping/<EnvName>.yml``); the package
installs them as the data of ``cj_envs.configs``, so an installed cj_envs finds them too.

:func:`find_config` resolves a config path as a user types it: relative to the working directory
when the file is there, else inside the shipped configs (``configs/residual/sac.yml`` or
``residual/sac.yml``), so the README's commands work from any directory.

:func:`load_yaml` is a safe loader that also reads the run files rl-baselines3-zoo writes
(``<env>/config.yml``, ``args.yml``): they are ``!!python/object/apply:collections.OrderedDict``
lists of ``[key, value]`` pairs, which are read as plain dicts (no Python object is built).
"""

from __future__ import annotations

import copy
import functools
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

__all__ = ["configs_dir", "resource_path", "find_config", "load_yaml"]


def configs_dir() -> Path:
    """The directory holding the shipped configs."""
    return Path(str(resources.files("cj_envs.configs")))


def resource_path(*parts: str) -> Path | None:
    """Path of a shipped config file (``resource_path("randomization", "WristSuture.yml")``), or None."""
    path = configs_dir().joinpath(*parts)
    return path if path.is_file() else None


def find_config(path: str | Path) -> Path:
    """The config file ``path`` names: as given (relative to the working directory) if it exists,
    else the shipped one (``configs/<...>`` or ``<...>`` under :func:`configs_dir`).

    Raises ``FileNotFoundError`` naming both places looked in."""
    given = Path(path).expanduser()
    if given.is_file():
        return given
    if not given.is_absolute():
        parts = given.parts[1:] if given.parts[:1] == ("configs",) else given.parts
        shipped = configs_dir().joinpath(*parts) if parts else None
        if shipped is not None and shipped.is_file():
            return shipped
    if given.is_dir():
        raise FileNotFoundError(f"config file {path} is a folder, not a YAML file")
    where = f"{Path.cwd()}" if given.is_absolute() else f"{Path.cwd()} nor in the shipped configs ({configs_dir()})"
    raise FileNotFoundError(f"config file not found: {path} (not in {where})")


class _Loader(yaml.SafeLoader):
    """Safe loader that refuses duplicate keys (a silent override is a config bug)."""


def _construct_mapping(loader: _Loader, node: yaml.MappingNode, deep: bool = False) -> dict:
    # keys written twice in one mapping are an error; keys a YAML merge (<<: *anchor) brings in
    # may be overridden by the mapping's own keys, which is what merges are for
    seen = set()
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":
            continue
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(None, None, f"duplicate key {key!r}", key_node.start_mark)
        seen.add(key)
    loader.flatten_mapping(node)  # merged entries first, the mapping's own after them
    return {loader.construct_object(k, deep=deep): loader.construct_object(v, deep=deep) for k, v in node.value}


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)

_ORDERED_DICT_TAG = "tag:yaml.org,2002:python/object/apply:collections.OrderedDict"


def _construct_ordered_dict(loader: _Loader, node: yaml.Node) -> dict:
    """rl_zoo3's ``OrderedDict`` dump: a sequence holding one sequence of [key, value] pairs."""
    value = loader.construct_sequence(node, deep=True) if isinstance(node, yaml.SequenceNode) else None
    pairs = value[0] if value and len(value) == 1 and isinstance(value[0], list) else None
    if pairs is None or not all(isinstance(p, list) and len(p) == 2 for p in pairs):
        raise yaml.constructor.ConstructorError(
            None, None, "an OrderedDict that is not a list of [key, value] pairs (as rl_zoo3 writes it)",
            node.start_mark)
    out = {}
    for key, val in pairs:
        if key in out:
            raise yaml.constructor.ConstructorError(None, None, f"duplicate key {key!r}", node.start_mark)
        out[key] = val
    return out


_Loader.add_constructor(_ORDERED_DICT_TAG, _construct_ordered_dict)
# a tuple given on the zoo's command line (``--hyperparams train_freq:"(1, 'episode')"``) is dumped so
_Loader.add_constructor("tag:yaml.org,2002:python/tuple",
                        lambda loader, node: tuple(loader.construct_sequence(node, deep=True)))


@functools.lru_cache(maxsize=64)
def _load_cached(path: str, mtime: float) -> Any:
    with open(path, encoding="utf-8") as fh:
        return yaml.load(fh, Loader=_Loader)


def load_yaml(path: str | Path) -> Any:
    """Parse a YAML file (cached until the file changes); ``{}`` for an empty file."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"config file not found: {p}")
    try:
        data = _load_cached(str(p.resolve()), p.stat().st_mtime)
    except yaml.YAMLError as exc:  # one line, naming the file and where in it
        mark = getattr(exc, "problem_mark", None)
        at = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ValueError(f"{p}: not a YAML file cj_envs can read{at}: {problem}") from exc
    return {} if data is None else copy.deepcopy(data)  # callers may edit what they get
