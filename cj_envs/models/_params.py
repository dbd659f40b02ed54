"""Shared machinery for the frozen parameter dataclasses of the models.

Every model's ``<System>Params`` is a frozen dataclass whose fields are declared with
:func:`param`, which records the unit, the admissible range and a one-line description in the
field metadata. That metadata is what lets domain randomization (``cj_envs.randomization``)
reject impossible draws (a negative modulus, ``mu < 0``) at construction and name the key, and
what lets docs and error messages say the unit of every quantity.

Pure Python/numpy: no gymnasium import here or in any model.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from typing import Any

import numpy as np

__all__ = ["param", "validate_params", "param_info", "ParamInfo", "scalar_fields", "stack_params"]


@dataclasses.dataclass(frozen=True)
class ParamInfo:
    """What the metadata of one parameter field says."""

    name: str
    unit: str
    low: float  # inclusive lower bound (-inf when unbounded)
    high: float  # inclusive upper bound (+inf when unbounded)
    doc: str
    positive: bool  # strictly > 0 (moduli, lengths, masses)
    kind: str = ""  # the declared type: "float", "int", "tuple[float, ...]", "str", … ("" if unknown)


def param(
    default: Any,
    unit: str,
    doc: str = "",
    *,
    low: float = -math.inf,
    high: float = math.inf,
    positive: bool = False,
) -> Any:
    """Declare a parameter field: ``E: float = param(60e3, "MPa", "NiTi modulus", positive=True)``.

    ``positive`` means strictly greater than zero (use it for moduli, lengths and masses);
    ``low``/``high`` are inclusive bounds (``mu: ... low=0.0``). Non-scalar defaults (tuples)
    are allowed; bounds then apply element-wise.
    """
    meta = {"unit": unit, "doc": doc, "low": float(low), "high": float(high), "positive": bool(positive)}
    return dataclasses.field(default=default, metadata=meta)


def param_info(params_or_cls: Any) -> dict[str, ParamInfo]:
    """``{field name: ParamInfo}`` of a params dataclass (instance or class)."""
    out = {}
    for f in dataclasses.fields(params_or_cls):
        m = f.metadata
        out[f.name] = ParamInfo(
            name=f.name,
            unit=m.get("unit", ""),
            low=m.get("low", -math.inf),
            high=m.get("high", math.inf),
            doc=m.get("doc", ""),
            positive=m.get("positive", False),
            kind=_declared_kind(f.type),
        )
    return out


def _declared_kind(t: Any) -> str:
    if isinstance(t, str):  # ``from __future__ import annotations``
        return t.replace(" ", "")
    return (t.__name__ if isinstance(t, type) else str(t)).replace(" ", "")


def scalar_fields(params: Any) -> list[str]:
    """Names of the fields holding a real number (the ones randomization may scale or draw)."""
    return [
        f.name
        for f in dataclasses.fields(params)
        if isinstance(getattr(params, f.name), (int, float)) and not isinstance(getattr(params, f.name), bool)
    ]


def _is_real(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))


def _is_real_array(v: Any) -> bool:
    return isinstance(v, np.ndarray) and v.dtype.kind in "iuf"


def _check_type(info: ParamInfo, value: Any, owner: str) -> None:
    """``TypeError`` naming the field when a number (or a tuple of numbers) is declared and the
    value is not one (``mu="0.3"``, ``E=None``); numpy scalars and real arrays (a batch) pass.
    Integrality and element counts are the owning dataclass's own checks."""
    field = f"{owner}.{info.name}"
    unit = f", {info.unit}" if info.unit else ""
    if info.kind in ("float", "int"):
        if not (_is_real(value) or _is_real_array(value)):
            raise TypeError(
                f"{field} must be a number ({info.kind}{unit}), got {value!r} of type {type(value).__name__}"
            )
    elif info.kind in ("tuple[float,...]", "tuple[int,...]"):
        ok = _is_real_array(value) or (isinstance(value, (tuple, list)) and all(_is_real(v) for v in value))
        if not ok:
            raise TypeError(f"{field} must be a tuple of numbers ({info.kind}{unit}), got {value!r}")
    elif info.kind == "str" and not isinstance(value, (str, np.ndarray)):
        raise TypeError(f"{field} must be a string, got {value!r} of type {type(value).__name__}")


def check_value(info: ParamInfo, value: Any, owner: str) -> None:
    """Raise ``ValueError`` naming the field when ``value`` is outside its admissible range, and
    ``TypeError`` naming it when the value is not of the declared kind (a string for a number)."""
    _check_type(info, value, owner)
    if isinstance(value, np.ndarray):  # a batch of values: every element is checked
        values = value.astype(float).ravel().tolist() if value.dtype.kind in "biuf" else ()
    else:
        values = value if isinstance(value, (tuple, list)) else (value,)
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            try:
                v = float(v)
            except (TypeError, ValueError):
                continue  # strings, nested tuples: checked by the owning dataclass itself
        if not math.isfinite(v):
            raise ValueError(f"{owner}.{info.name} = {value!r} is not finite ({info.unit})")
        if info.positive and v <= 0:
            raise ValueError(f"{owner}.{info.name} = {value!r} must be > 0 ({info.unit})")
        if v < info.low or v > info.high:
            raise ValueError(
                f"{owner}.{info.name} = {value!r} is outside [{info.low}, {info.high}] ({info.unit})"
            )


def validate_params(params: Any) -> None:
    """Check every field against its declared range; call it from ``__post_init__``."""
    owner = type(params).__name__
    for name, info in param_info(params).items():
        check_value(info, getattr(params, name), owner)


def stack_params(params_seq: Any) -> Any:
    """One params object for a batch: each scalar field that differs across ``params_seq``
    becomes an array of shape ``(n,)`` (fields equal in every element stay scalars, so the
    nominal batch costs nothing extra); nested params dataclasses are stacked field by field.

    The result is an instance of the same class built without ``__post_init__`` (each element
    was validated when it was made), so its derived properties (``params.EI``…) evaluate to
    arrays too, provided the model computes them with numpy rather than ``math``. Models take it
    wherever they take params and broadcast its fields against their leading batch axis (a field
    of shape ``(n,)`` needs ``[:, None]`` against per-env arrays of shape ``(n, k)``).
    """
    seq = list(params_seq)
    if not seq:
        raise ValueError("stack_params needs at least one params object")
    cls = type(seq[0])
    if not dataclasses.is_dataclass(cls) or any(type(p) is not cls for p in seq):
        names = sorted({type(p).__name__ for p in seq})
        raise TypeError(f"stack_params needs params dataclasses of one class, got {names}")
    if len(seq) == 1:
        return seq[0]
    obj = object.__new__(cls)
    for f in dataclasses.fields(cls):
        values = [getattr(p, f.name) for p in seq]
        first = values[0]
        if dataclasses.is_dataclass(first):
            value = stack_params(values)
        elif all(_same(v, first) for v in values[1:]):
            value = first
        elif isinstance(first, (int, float)) and not isinstance(first, bool):
            value = np.asarray(values, dtype=float)
        elif isinstance(first, (tuple, list, np.ndarray)):
            value = np.asarray(values, dtype=float)
        else:  # strings (a material name) and other labels: kept per element
            value = np.asarray(values, dtype=object)
        object.__setattr__(obj, f.name, value)
    return obj


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return bool(np.array_equal(a, b))
    try:
        return bool(a == b)
    except (TypeError, ValueError):
        return a is b
