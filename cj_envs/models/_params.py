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

__all__ = ["param", "validate_params", "param_info", "ParamInfo", "scalar_fields", "stack_params", "update_stacked"]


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
        else:  # numbers and tuples as floats; strings (a material name) and other labels per element
            value = _as_rows(values)
        object.__setattr__(obj, f.name, value)
    return obj


def update_stacked(stacked: Any, idx: Any, params_seq: Any, n: int) -> Any:
    """The :func:`stack_params` of ``n`` params after the elements ``idx`` got ``params_seq``
    (``params_seq[j]`` is element ``idx[j]``'s), from the previous stacked object ``stacked``.

    What a vector env needs when some of its envs reset: the cost grows with ``len(idx)`` and the
    number of fields, not with ``n`` (a field that is an array is copied and its rows written; a
    field still shared by every element stays a scalar; one that the new params make differ
    becomes an array). Neither ``stacked`` nor its arrays are modified, so the object the caller
    handed to a model before stays valid. Its fields hold the values ``stack_params`` would give
    for the whole list (an array field may hold equal values where ``stack_params`` would have a
    scalar; models broadcast either). Every ``idx`` row given: exactly ``stack_params`` of them.
    ``stacked`` may be a plain params object (every element has it) when ``n`` is given.
    """
    seq = list(params_seq)
    rows = np.asarray(idx, dtype=np.intp).reshape(-1)
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"update_stacked: n must be an integer >= 1 (the number of elements), got {n!r}")
    if len(seq) != rows.size:
        raise ValueError(f"update_stacked: {len(seq)} params for {rows.size} rows in idx")
    if rows.size and (rows.min() < 0 or rows.max() >= n):
        raise ValueError(f"update_stacked: idx must lie in [0, {n}), got {rows.min()} … {rows.max()}")
    cls = type(stacked)
    if not dataclasses.is_dataclass(cls) or any(type(p) is not cls for p in seq):
        names = sorted({type(p).__name__ for p in [stacked, *seq]})
        raise TypeError(f"update_stacked needs params dataclasses of one class, got {names}")
    if not seq:
        return stacked
    if np.unique(rows).size != rows.size:
        raise ValueError("update_stacked: idx names an element twice")
    if rows.size == n:  # every element new: the stack of them, in element order
        order = np.argsort(rows)
        return stack_params([seq[j] for j in order])
    return _update_fields(stacked, rows, seq, n)


def _update_fields(stacked: Any, rows: np.ndarray, seq: list[Any], n: int) -> Any:
    obj = object.__new__(type(stacked))
    for f in dataclasses.fields(stacked):
        cur = getattr(stacked, f.name)
        values = [getattr(p, f.name) for p in seq]
        if dataclasses.is_dataclass(cur):
            value = _update_fields(cur, rows, values, n)
        elif isinstance(cur, np.ndarray) and cur.ndim >= 1 and cur.shape[0] == n and not _is_element(cur, values[0]):
            value = cur.copy()  # an array over the elements: write the new rows
            value[rows] = _as_rows(values, value.dtype)
        elif all(_same(v, cur) for v in values):
            value = cur
        else:  # shared until now, differs from here on: an array over the elements
            col = _as_rows([cur])
            value = np.empty((n, *col.shape[1:]), dtype=col.dtype)
            value[:] = col[0]
            value[rows] = _as_rows(values, value.dtype)
        object.__setattr__(obj, f.name, value)
    return obj


def _is_element(arr: np.ndarray, element_value: Any) -> bool:
    """Whether ``arr`` is one element's value (a tuple field kept shared) rather than rows over elements."""
    return isinstance(element_value, (tuple, list, np.ndarray)) and np.shape(element_value) == arr.shape


def _as_rows(values: list[Any], dtype: Any = None) -> np.ndarray:
    """Per-element values as rows, typed as :func:`stack_params` types them: numbers and tuples
    of numbers as floats, anything else (a material name) as objects; as ``dtype`` when given."""
    first = values[0]
    numeric = (isinstance(first, (int, float)) and not isinstance(first, bool)) or isinstance(
        first, (tuple, list, np.ndarray))
    if numeric and (dtype is None or np.dtype(dtype).kind != "O"):
        return np.asarray(values, dtype=float)
    col = np.empty(len(values), dtype=object)
    for j, v in enumerate(values):  # element-wise: a tuple stays one entry
        col[j] = v
    return col


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return bool(np.array_equal(a, b))
    try:
        return bool(a == b)
    except (TypeError, ValueError):
        return a is b
