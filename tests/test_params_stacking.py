"""models._params.update_stacked against stack_params of the whole list (the vector envs' resets)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cj_envs.models._params import stack_params, update_stacked
from cj_envs.models.helical_joint import HelicalJointParams, HelicalSeriesParams
from cj_envs.models.notched_tube import NotchedTubeParams
from cj_envs.models.pneumatic_wrist import WristParams


def _assert_same_values(got, want, n):
    """Every field of ``got`` equals ``want``'s for each of the n elements (a scalar of one and an
    array of equal values of the other count as the same); nested params field by field."""
    assert type(got) is type(want)
    for f in dataclasses.fields(want):
        g, w = getattr(got, f.name), getattr(want, f.name)
        if dataclasses.is_dataclass(w):
            _assert_same_values(g, w, n)
            continue
        ga, wa = np.asarray(g), np.asarray(w)
        if wa.dtype == object or ga.dtype == object or wa.dtype.kind == "U":
            gl = list(np.broadcast_to(ga, (n,))) if ga.ndim <= 1 else None
            wl = list(np.broadcast_to(wa, (n,))) if wa.ndim <= 1 else None
            assert gl == wl, f.name
            continue
        shape = np.broadcast_shapes(ga.shape, wa.shape)
        np.testing.assert_array_equal(np.broadcast_to(ga, shape), np.broadcast_to(wa, shape), err_msg=f.name)
        if ga.ndim and ga.shape[0] == n and wa.ndim and wa.shape[0] == n:
            assert ga.dtype == wa.dtype, f.name


def _wrist(rng):
    base = WristParams()
    return dataclasses.replace(base, mu=base.mu * rng.uniform(0.8, 1.2), C=base.C * rng.uniform(0.8, 1.2))


def _tube(rng):
    base = NotchedTubeParams()
    return dataclasses.replace(base, E=base.E * rng.uniform(0.9, 1.1), mu=float(rng.uniform(0.05, 0.3)))


def _series(rng):
    s = HelicalSeriesParams()
    if rng.random() < 0.5:
        s = s.with_distal_material(str(rng.choice(["In718", "316L", "TC4"])))
    return dataclasses.replace(s, modulus_factor=float(rng.uniform(0.9, 1.1)))


def _joint(rng):
    p = HelicalJointParams.from_material(str(rng.choice(["TC4", "316L", "AlSi10Mg"])))
    return dataclasses.replace(p, lambda_theta=float(rng.uniform(1.0, 1.3)))


@pytest.mark.parametrize("make", [_wrist, _tube, _series, _joint])
def test_update_stacked_equals_stack_params_of_the_whole_list(make):
    rng = np.random.default_rng(0)
    n = 9
    nominal = make(rng).__class__()
    params = [nominal] * n
    stacked = nominal  # every element nominal: the plain params object
    for rows in ([2], [0, 5, 8], list(range(n)), [7, 1], [4], [3, 6]):
        new = [make(rng) for _ in rows]
        before = stacked
        snapshot = {f.name: np.array(getattr(before, f.name), copy=True)
                    for f in dataclasses.fields(before) if isinstance(getattr(before, f.name), np.ndarray)}
        for i, p in zip(rows, new, strict=True):
            params[i] = p
        stacked = update_stacked(stacked, rows, new, n)
        _assert_same_values(stacked, stack_params(params), n)
        for name, arr in snapshot.items():  # the previous object is left as it was
            np.testing.assert_array_equal(getattr(before, name), arr)


def test_update_stacked_keeps_shared_fields_scalar_and_back_to_nominal():
    n = 6
    p0 = WristParams()
    hard = dataclasses.replace(p0, mu=0.5)
    s = update_stacked(p0, [3], [p0], n)
    assert isinstance(s.mu, float)  # nothing differs: nothing becomes an array
    s = update_stacked(s, [1, 4], [hard, hard], n)
    np.testing.assert_array_equal(s.mu, [p0.mu, 0.5, p0.mu, p0.mu, 0.5, p0.mu])
    assert isinstance(s.C, float) and s.C == p0.C
    s = update_stacked(s, [1], [p0], n)
    np.testing.assert_array_equal(s.mu, [p0.mu, p0.mu, p0.mu, p0.mu, 0.5, p0.mu])
    full = update_stacked(s, [5, 4, 3, 2, 1, 0], [p0] * 6, n)  # every row: stack_params itself
    assert isinstance(full.mu, float) and full.mu == p0.mu


def test_update_stacked_cost_does_not_grow_with_n():
    """Resetting 4 of 4096 envs touches 4 params objects, not 4096 (the point of the function)."""
    import time

    rng = np.random.default_rng(1)
    n = 4096
    params = [_wrist(rng) for _ in range(n)]
    stacked = stack_params(params)
    news = [[_wrist(rng) for _ in range(4)] for _ in range(10)]
    t0 = time.process_time()  # CPU time: other processes on the machine do not count
    stack_params(params)
    t_full = time.process_time() - t0
    t0 = time.process_time()
    for new in news:
        update_stacked(stacked, [1, 100, 2000, 4095], new, n)
    t_rows = (time.process_time() - t0) / 10
    assert t_rows < 0.25 * t_full, (t_rows, t_full)


def test_update_stacked_refuses_bad_input():
    p = WristParams()
    with pytest.raises(ValueError, match="n must be an integer"):
        update_stacked(p, [0], [p], 0)
    with pytest.raises(ValueError, match="2 params for 1 rows"):
        update_stacked(p, [0], [p, p], 4)
    with pytest.raises(ValueError, match=r"idx must lie in \[0, 4\)"):
        update_stacked(p, [4], [p], 4)
    with pytest.raises(ValueError, match="twice"):
        update_stacked(p, [1, 1], [p, p], 4)
    with pytest.raises(TypeError, match="one class"):
        update_stacked(p, [0], [NotchedTubeParams()], 4)
    assert update_stacked(p, [], [], 4) is p
