"""Domain randomization: one declarative mechanism for every env.

A *spec* maps names to distributions::

    {"mu": {"dist": "uniform", "low": 0.7, "high": 1.1},            # absolute value of a field
     "EsIs": {"dist": "normal", "mean": 1.0, "std": 0.1, "low": 0.7, "high": 1.3, "relative": True},
     "friction": {"dist": "uniform", "low": 0.8, "high": 1.25},    # a group: always a factor
     "material": {"dist": "choice", "values": ["TC4", "316L"]}}     # a choice the params offer

A name is one of

* a scalar field of the env's params dataclass — drawn as an absolute value, or with
  ``relative: true`` as a factor on the nominal value;
* a *group* of fields declared by the params class in ``RANDOMIZATION_GROUPS`` (the shared
  names "friction", "modulus", "lambda", "mass", "thermal", …) — one factor multiplies every
  field of the group;
* a *choice* the params class offers through ``RANDOMIZATION_CHOICES`` (e.g. "material"): a
  name → method-name map; the method ``params.<method>(value)`` returns the new params.

Distributions: ``uniform`` (low, high), ``loguniform`` (low, high > 0), ``normal`` (mean,
std, clipped to the required low/high), ``choice`` (values, optional probabilities ``p``),
``constant`` (value). Draws come from the env's seeded generator at reset, are applied with
``dataclasses.replace`` in the order choices → fields → groups, and are reported as
``{name: value}`` (``info["randomized"]`` at reset).

A spec is validated when it is built (so when the env is made, never at a later reset), and
``ValueError`` names the key of

* an unknown name, distribution or key; a bound, mean, std or value that is not a number (a
  string, None); a ``relative`` that is not a bool; a normal whose mean lies outside its clip
  bounds; a continuous distribution (or ``relative``) on an integer field (``N``, ``n_beams``:
  use ``choice`` or ``constant`` with integers);
* a range that gives an impossible value of one field (a negative modulus, ``mu < 0``: the
  bounds declared by :func:`cj_envs.models._params.param`);
* a range that breaks a constraint *between* fields that the params class checks in its
  ``__post_init__`` (the tube's ``inner_radius`` below its ``outer_radius``, the helical joint's
  ``D_I`` below ``D_o``, the lattice's ``T_ambient`` below ``T_solidify``). The params are built,
  through the same path a draw takes, at the corners of the spec's support: the centre of every
  range; each key at its low and at its high (each choice at each value) with the others at their
  centres; and every combination of lows and highs when there are at most
  :data:`MAX_CORNERS` of them, else the all-low and all-high ones. The constraints of these
  models are monotone in each field, so a range that passes its corners gives valid draws.

Presets ``"nominal"``, ``"moderate"``, ``"wide"`` (and any other) are defined per env in
``configs/randomization/<EnvName>.yml`` (EnvName = the ID without namespace and version).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import numbers
from collections.abc import Mapping
from typing import Any

import numpy as np

from cj_envs.config_files import load_yaml, resource_path
from cj_envs.models._params import check_value, param_info

__all__ = ["Randomizer", "load_preset", "preset_names", "env_config_name", "apply_shift"]

_DIST_KEYS: dict[str, tuple[set[str], set[str]]] = {
    # dist: (required keys, optional keys) besides "dist" and "relative"
    "uniform": ({"low", "high"}, set()),
    "loguniform": ({"low", "high"}, set()),
    "normal": ({"mean", "std", "low", "high"}, set()),
    "choice": ({"values"}, {"p"}),
    "constant": ({"value"}, set()),
}


def env_config_name(env_id: str) -> str:
    """The stem of an env's config files: the ``config_name`` of the class registered for
    ``env_id`` (IDs that share a class share presets), else the ID without namespace and
    version (``"cj_envs/WristSuture-v0"`` → ``"WristSuture"``); a bare stem is returned as is."""
    if "/" in env_id or "-v" in env_id:
        import gymnasium as gym

        from cj_envs.registration import env_class

        try:
            return env_class(env_id).config_name
        except (gym.error.Error, AttributeError):  # not registered, or no config_name: use the ID
            pass
    return env_id.split("/")[-1].rsplit("-v", 1)[0]


def preset_names(env_id: str) -> list[str]:
    """Names of the randomization presets defined for ``env_id``."""
    path = resource_path("randomization", f"{env_config_name(env_id)}.yml")
    if path is None:
        return ["nominal"]
    return sorted(set(load_yaml(path)) | {"nominal"})


def load_preset(env_id: str, preset: str) -> dict[str, Any]:
    """The spec dict of preset ``preset`` for ``env_id`` (``"nominal"`` is always ``{}``)."""
    path = resource_path("randomization", f"{env_config_name(env_id)}.yml")
    presets = load_yaml(path) if path is not None else {}
    if preset == "nominal" and preset not in presets:
        return {}
    if preset not in presets:
        known = ", ".join(sorted(set(presets) | {"nominal"}))
        raise ValueError(f"unknown randomization preset {preset!r} for {env_id}; known: {known}")
    spec = presets[preset] or {}
    if not isinstance(spec, Mapping):
        raise ValueError(f"randomization preset {preset!r} of {env_id} must be a mapping, got {type(spec)}")
    return dict(spec)


#: at most this many combinations of lows and highs are all built when a spec is checked
MAX_CORNERS = 64


def _is_number(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _check_dist(name: str, d: Any) -> dict[str, Any]:
    if not isinstance(d, Mapping):
        raise ValueError(f"randomization[{name!r}] must be a mapping with a 'dist' key, got {d!r}")
    d = dict(d)
    kind = d.get("dist")
    if kind not in _DIST_KEYS:
        raise ValueError(f"randomization[{name!r}]: unknown dist {kind!r}; expected one of {sorted(_DIST_KEYS)}")
    required, optional = _DIST_KEYS[kind]
    keys = set(d) - {"dist", "relative"}
    missing = required - keys
    if missing:
        raise ValueError(f"randomization[{name!r}] ({kind}) is missing {sorted(missing)}")
    extra = keys - required - optional
    if extra:
        raise ValueError(f"randomization[{name!r}] ({kind}) has unknown keys {sorted(extra)}")
    if "relative" in d and not isinstance(d["relative"], (bool, np.bool_)):
        raise ValueError(f"randomization[{name!r}]: relative must be true or false, got {d['relative']!r}")
    if kind in ("uniform", "loguniform", "normal"):
        for key in ("low", "high", "mean", "std"):
            if key in d and not _is_number(d[key]):
                raise ValueError(f"randomization[{name!r}] ({kind}): {key} must be a number, got {d[key]!r}")
        lo, hi = float(d["low"]), float(d["high"])
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
            raise ValueError(f"randomization[{name!r}]: need finite low <= high, got low={lo}, high={hi}")
        if kind == "loguniform" and lo <= 0:
            raise ValueError(f"randomization[{name!r}] (loguniform): low must be > 0, got {lo}")
        if kind == "normal":
            if not float(d["std"]) >= 0 or not math.isfinite(float(d["std"])):
                raise ValueError(f"randomization[{name!r}] (normal): std must be finite and >= 0, got {d['std']}")
            if not lo <= float(d["mean"]) <= hi:
                raise ValueError(
                    f"randomization[{name!r}] (normal): mean {d['mean']} lies outside its clip bounds "
                    f"[{lo}, {hi}]: most draws would sit on a bound"
                )
    if kind == "choice":
        values = d["values"]
        if not isinstance(values, (list, tuple)) or not values:
            raise ValueError(f"randomization[{name!r}] (choice): values must be a non-empty list")
        if "p" in d:
            try:
                p = np.asarray(d["p"], dtype=float)
            except (TypeError, ValueError):
                p = np.array([np.nan])  # reported below
            if p.shape != (len(values),) or np.any(p < 0) or not np.isclose(p.sum(), 1.0):
                raise ValueError(
                    f"randomization[{name!r}] (choice): p must be {len(values)} probabilities summing to 1"
                )
    return d


def _centre(d: Mapping[str, Any]) -> Any:
    """A value inside the support: the middle of a range (geometric for loguniform)."""
    kind = d["dist"]
    if kind == "choice":
        return d["values"][0]
    if kind == "constant":
        return d["value"]
    if kind == "normal":
        return float(d["mean"])
    if kind == "loguniform":
        return math.sqrt(float(d["low"]) * float(d["high"]))
    return 0.5 * (float(d["low"]) + float(d["high"]))


def _integer_fields(cls: type) -> set[str]:
    return {f.name for f in dataclasses.fields(cls) if f.type in (int, "int")}


def _support(d: Mapping[str, Any]) -> list[Any]:
    """The extreme values a distribution can produce (all values for choice/constant)."""
    kind = d["dist"]
    if kind == "choice":
        return list(d["values"])
    if kind == "constant":
        return [d["value"]]
    return [float(d["low"]), float(d["high"])]


def _draw(d: Mapping[str, Any], rng: np.random.Generator) -> Any:
    kind = d["dist"]
    if kind == "uniform":
        return float(rng.uniform(d["low"], d["high"]))
    if kind == "loguniform":
        return float(math.exp(rng.uniform(math.log(d["low"]), math.log(d["high"]))))
    if kind == "normal":
        return float(np.clip(rng.normal(d["mean"], d["std"]), d["low"], d["high"]))
    if kind == "choice":
        i = int(rng.choice(len(d["values"]), p=d.get("p")))
        v = d["values"][i]
        return v.item() if isinstance(v, np.generic) else v
    return d["value"]


class Randomizer:
    """A validated spec bound to a params dataclass; :meth:`sample` draws and applies it."""

    def __init__(self, spec: Mapping[str, Any] | None, nominal: Any, *, env_id: str = "") -> None:
        self.nominal = nominal
        self.env_id = env_id
        self.spec: dict[str, dict[str, Any]] = {}
        cls = type(nominal)
        infos = param_info(nominal)
        groups: Mapping[str, tuple[str, ...]] = getattr(cls, "RANDOMIZATION_GROUPS", {})
        choices: Mapping[str, str] = getattr(cls, "RANDOMIZATION_CHOICES", {})
        where = f" for {env_id}" if env_id else ""
        integers = _integer_fields(cls)
        if spec is not None and not isinstance(spec, Mapping):
            raise TypeError(f"a randomization spec must be a mapping of names to distributions, got {type(spec)}")
        for name, dist in (spec or {}).items():
            d = _check_dist(name, dist)
            support = _support(d)
            if name in choices:
                if d.get("relative"):
                    raise ValueError(f"randomization[{name!r}] is a choice; 'relative' does not apply")
                for v in support:  # every value must build valid params
                    try:
                        getattr(nominal, choices[name])(v)
                    except (ValueError, KeyError) as exc:
                        raise ValueError(f"randomization[{name!r}]: value {v!r} is not possible: {exc}") from exc
            elif name in groups:
                for v in support:
                    if not _is_number(v) or not v > 0:
                        raise ValueError(
                            f"randomization[{name!r}] is a group factor and must stay > 0, got {v!r}"
                        )
                    for field in groups[name]:
                        check_value(infos[field], getattr(nominal, field) * v, f"randomization[{name!r}] → {field}")
            elif name in infos and _is_number(getattr(nominal, name)):
                if name in integers and (d["dist"] not in ("choice", "constant") or d.get("relative")):
                    raise ValueError(
                        f"randomization[{name!r}]: {cls.__name__}.{name} is an integer field; give it a choice "
                        f"or a constant of integers, not a {'relative ' if d.get('relative') else ''}{d['dist']}"
                    )
                base = getattr(nominal, name) if d.get("relative") else 1.0
                for v in support:
                    if not _is_number(v):
                        raise ValueError(f"randomization[{name!r}]: values must be numbers, got {v!r}")
                    if name in integers and not isinstance(v, numbers.Integral):
                        raise ValueError(
                            f"randomization[{name!r}]: {cls.__name__}.{name} is an integer field, got {v!r}"
                        )
                    check_value(infos[name], base * v, f"randomization[{name!r}]")
            else:
                known = sorted(set(n for n in infos if isinstance(getattr(nominal, n), (int, float))))
                raise ValueError(
                    f"randomization[{name!r}]: unknown parameter{where}; known fields: {', '.join(known)}; "
                    f"groups: {', '.join(sorted(groups)) or 'none'}; choices: {', '.join(sorted(choices)) or 'none'}"
                )
            self.spec[name] = d
        self._groups = groups
        self._choices = choices
        self._check_corners()

    def _corners(self) -> list[tuple[str, list[str], dict[str, Any]]]:
        """(description, keys off their centre, draws) of the points :meth:`_check_corners` builds,
        most specific first."""
        centre = {name: _centre(d) for name, d in self.spec.items()}
        points = [("every key at the centre of its range", list(self.spec), dict(centre))]
        for name, d in self.spec.items():
            for v in _support(d):
                if v != centre[name]:
                    points.append((f"{name} = {v!r} with the other keys at their centres", [name], {**centre, name: v}))
        supports = {name: _support(d) for name, d in self.spec.items()}
        varying = [name for name, sup in supports.items() if len(sup) > 1]
        if len(varying) > 1:
            n_combos = math.prod(len(supports[name]) for name in varying)
            if n_combos <= MAX_CORNERS:
                combos = itertools.product(*(supports[name] for name in varying))
            else:
                combos = iter([tuple(supports[name][0] for name in varying),
                               tuple(supports[name][-1] for name in varying)])
            for combo in combos:
                point = {**centre, **dict(zip(varying, combo, strict=True))}
                desc = ", ".join(f"{name} = {point[name]!r}" for name in varying)
                points.append((f"the corner {desc}", varying, point))
        return points

    def _check_corners(self) -> None:
        """Build the params at the corners of the support through :meth:`_apply`, so that the
        params class's own checks (its ``__post_init__``) run on them now rather than at a reset."""
        if not self.spec:
            return
        cls = type(self.nominal).__name__
        where = f" for {self.env_id}" if self.env_id else ""
        for desc, keys, draws in self._corners():
            try:
                self._apply(draws)
            except (ValueError, KeyError, ArithmeticError) as exc:
                raise ValueError(f"randomization{keys}{where}: {desc} gives impossible {cls}: {exc}") from exc

    def check_with(self, check: Any, what: str) -> None:
        """Call ``check(params)`` (it raises ``ValueError`` for params it cannot take) on the params
        at every corner of the support: e.g. a backend that cannot simulate part of the range."""
        if not self.spec:
            return
        where = f" for {self.env_id}" if self.env_id else ""
        for desc, keys, draws in self._corners():
            try:
                check(self._apply(draws))
            except ValueError as exc:
                raise ValueError(f"randomization{keys}{where}: {desc} is not possible with {what}: {exc}") from exc

    @classmethod
    def from_arg(cls, randomization: str | Mapping[str, Any] | None, nominal: Any, env_id: str) -> Randomizer:
        """Build from the env's ``randomization=`` kwarg: a preset name, a spec dict or None."""
        if randomization is None:
            spec: Mapping[str, Any] = {}
        elif isinstance(randomization, str):
            spec = load_preset(env_id, randomization)
        elif isinstance(randomization, Mapping):
            spec = randomization
        else:
            raise TypeError(f"randomization must be a preset name, a dict or None, got {type(randomization)}")
        return cls(spec, nominal, env_id=env_id)

    @property
    def active(self) -> bool:
        return bool(self.spec)

    def sample(self, rng: np.random.Generator) -> tuple[Any, dict[str, Any]]:
        """Draw every entry of the spec; return (new params, {name: drawn value})."""
        if not self.spec:
            return self.nominal, {}
        draws = {name: _draw(d, rng) for name, d in self.spec.items()}
        return self._apply(draws), draws

    def _apply(self, draws: Mapping[str, Any]) -> Any:
        """The params for one value per spec key: choices, then fields, then group factors."""
        params = self.nominal
        for name, v in draws.items():
            if name in self._choices:
                params = getattr(params, self._choices[name])(v)
        changes: dict[str, float] = {}
        for name, v in draws.items():
            if name not in self._choices and name not in self._groups:
                changes[name] = getattr(self.nominal, name) * v if self.spec[name].get("relative") else v
        if changes:
            params = dataclasses.replace(params, **changes)
        factors: dict[str, float] = {}
        for name, v in draws.items():
            if name in self._groups:
                for field in self._groups[name]:
                    factors[field] = factors.get(field, 1.0) * v
        if factors:
            params = dataclasses.replace(params, **{f: getattr(params, f) * k for f, k in factors.items()})
        return params


def apply_shift(nominal: Any, shift: Mapping[str, Any]) -> Any:
    """Params shifted deterministically: ``{"friction": 1.5, "modulus": 0.8, "lambda": 1.08}``.

    Each value is a constant draw of :class:`Randomizer` (group or relative-field factors, or a
    choice), so the shifted evaluation domains of the benchmarks use the same checks.
    """
    spec = {}
    cls = type(nominal)
    for name, v in shift.items():
        relative = name not in getattr(cls, "RANDOMIZATION_GROUPS", {}) and name not in getattr(
            cls, "RANDOMIZATION_CHOICES", {}
        )
        spec[name] = {"dist": "constant", "value": v, **({"relative": True} if relative else {})}
    params, _ = Randomizer(spec, nominal).sample(np.random.default_rng(0))
    return params
