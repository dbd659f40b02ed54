"""Physics of the Field's-metal lattice model (cj_envs.models.fm_lattice, MODELS.md §L)."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from cj_envs.models import fm_lattice as fl
from cj_envs.models.fm_lattice import LatticeParams, LatticeReference

P = LatticeParams()
ALL_AXES = list(itertools.product(range(4), repeat=3))
GRID_BARS = [(v, v + 1) for v in range(21) if v % 3 != 2] + [(v, v + 3) for v in range(18)]


def _hat(xi):
    v, w = xi[:3], xi[3:]
    m = np.zeros((4, 4))
    m[:3, :3] = [[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]
    m[:3, 3] = v
    return m


def _signed_distance(points, seg, axis):
    """In-plane distance of flat-sheet points from an axis line, + towards the tip (test's own)."""
    w = fl.axis_directions()[axis - 1]
    n = np.array([-w[1], w[0]])
    n = n if n[1] > 0 else -n
    q = np.array([10.0, 20.0 * seg + 10.0])
    return (points[:, :2] - q) @ n


def _random_selection(rng):
    return np.array(ALL_AXES[rng.integers(len(ALL_AXES))]), rng.uniform(-1.5, 1.5, 3)


# ------------------------------------------------------------------------------------------
# parameters


def test_defaults_are_the_models_md_values():
    assert (P.grid_pitch, P.tendon_height, P.joint_stiffness) == (10.0, 3.0, 5.0)
    assert (P.T_ambient, P.T_melt, P.T_solidify, P.tau_heat, P.tau_cool) == (25.0, 62.0, 55.0, 8.0, 20.0)
    for group, names in LatticeParams.RANDOMIZATION_GROUPS.items():
        assert group in {"friction", "modulus", "lambda", "mass", "thermal"}
        for name in names:
            assert isinstance(getattr(P, name), float)
    assert dataclasses.replace(P, joint_stiffness=7.0).joint_stiffness == 7.0


@pytest.mark.parametrize(
    "field, value",
    [("joint_stiffness", -5.0), ("grid_pitch", 0.0), ("tau_cool", -1.0), ("silicone_memory", 1.5),
     ("tendon_height", math.nan)],
)
def test_bad_params_raise_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        LatticeParams(**{field: value})


def test_temperature_order_is_checked():
    with pytest.raises(ValueError, match="T_solidify"):
        LatticeParams(T_solidify=65.0)


# ------------------------------------------------------------------------------------------
# geometry and kinematics


def test_grid_has_21_vertices_and_nine_distinct_axes():
    v = fl.grid_vertices(P)
    assert v.shape == (21, 3)
    assert sorted(set(v[:, 0])) == [0.0, 10.0, 20.0] and sorted(set(v[:, 1])) == [0, 10, 20, 30, 40, 50, 60]
    tw = fl.flat_twists(P).reshape(9, 6)
    assert len({tuple(np.round(t, 9)) for t in tw}) == 9
    for (seg, _), xi in zip(itertools.product(range(3), range(3)), tw, strict=True):
        v_, w = xi[:3], xi[3:]
        assert np.linalg.norm(w) == pytest.approx(1.0)
        assert w @ v_ == pytest.approx(0.0, abs=1e-12)  # pure rotation: zero pitch
        # the axis passes through the segment centre: the velocity of q_i is zero
        q = fl.segment_centres(P)[seg]
        np.testing.assert_allclose(np.cross(w, q) + v_, 0.0, atol=1e-12)


def test_distal_sets_are_nested_along_the_chain():
    m = fl.distal_mask(P)
    for a1, a2 in itertools.product(range(3), repeat=2):
        assert not np.any(m[1, a2] & ~m[0, a1])
        assert not np.any(m[2, a2] & ~m[1, a1])
    # the test's own geometry agrees with the mask (strictly distal, on the line not moved)
    v = fl.grid_vertices(P)
    for seg, ax in itertools.product(range(3), range(1, 4)):
        np.testing.assert_array_equal(m[seg, ax - 1], _signed_distance(v, seg, ax) > 1e-9)


def test_twist_exponential_matches_the_matrix_exponential():
    rng = np.random.default_rng(0)
    for _ in range(20):
        w = rng.normal(size=3)
        w /= np.linalg.norm(w)
        xi = np.concatenate([rng.normal(size=3) * 10, w])  # general screw, pitch != 0
        th = rng.uniform(-3, 3)
        np.testing.assert_allclose(fl.twist_exp(xi, th), expm(_hat(xi) * th), atol=1e-10)


@pytest.mark.parametrize("axes", ALL_AXES)
def test_zero_angles_give_the_flat_lattice(axes):
    np.testing.assert_allclose(fl.vertices(axes, np.zeros(3), P), fl.grid_vertices(P), atol=1e-12)
    np.testing.assert_allclose(fl.tip_pose(axes, np.zeros(3), P)[:3, 3], [10, 60, 0], atol=1e-12)


def test_solid_segment_angle_is_ignored():
    a = fl.vertices((3, 0, 1), (0.4, 0.0, 0.7), P)
    b = fl.vertices((3, 0, 1), (0.4, 2.5, 0.7), P)
    np.testing.assert_array_equal(a, b)


def test_batched_kinematics_equals_one_by_one():
    rng = np.random.default_rng(1)
    axes = np.array([ALL_AXES[i] for i in rng.integers(0, 64, 10)])
    ang = rng.uniform(-1, 1, (10, 3))
    batch = fl.vertices(axes, ang, P)
    tip = fl.tip_pose(axes, ang, P)
    for i in range(10):
        np.testing.assert_allclose(batch[i], fl.vertices(axes[i], ang[i], P), atol=1e-12)
        np.testing.assert_allclose(tip[i], fl.tip_pose(axes[i], ang[i], P), atol=1e-12)
    shape = fl.lattice_shape(axes, ang, P)
    np.testing.assert_array_equal(shape.vertices, batch)
    np.testing.assert_array_equal(shape.tip, tip)
    np.testing.assert_array_equal(shape.eyelets, fl.eyelet_positions(axes, ang, P))


def test_bars_and_rigid_pieces_keep_their_lengths():
    """Metal is inextensible: every grid bar, and every pair inside one rigid piece, keeps its
    length for any axis selection and angles (pieces found from the test's own geometry)."""
    rng = np.random.default_rng(2)
    v0 = fl.grid_vertices(P)
    d0 = np.linalg.norm(v0[:, None] - v0[None], axis=-1)
    for _ in range(60):
        axes, ang = _random_selection(rng)
        v = fl.vertices(axes, ang, P)
        d = np.linalg.norm(v[:, None] - v[None], axis=-1)
        for i, j in GRID_BARS:
            assert d[i, j] == pytest.approx(10.0, abs=1e-9)
        sd = np.stack([_signed_distance(v0, s, a) if a else np.full(21, -1.0) for s, a in enumerate(axes)])
        signature = sd > 1e-9  # (3, 21) moves with joint s
        on_line = np.abs(sd) <= 1e-9
        for s in range(3):
            for p in np.flatnonzero(on_line[s]):
                # a vertex on an axis line belongs to the pieces on both sides of it
                for side in (False, True):
                    sig = signature[:, p].copy()
                    sig[s] = side
                    piece = np.flatnonzero(np.all(signature == sig[:, None], axis=0))
                    np.testing.assert_allclose(d[p, piece], d0[p, piece], atol=1e-9)
        for sig in {tuple(c) for c in signature.T}:
            piece = np.flatnonzero(np.all(signature == np.array(sig)[:, None], axis=0))
            np.testing.assert_allclose(d[np.ix_(piece, piece)], d0[np.ix_(piece, piece)], atol=1e-9)


def test_fig1a_transverse_axes_roll_up_in_a_plane():
    th = 0.5
    v = fl.vertices((3, 3, 3), (th, th, th), P)
    np.testing.assert_allclose(v[:, 0], fl.grid_vertices(P)[:, 0], atol=1e-12)  # no motion along x
    rows = v.reshape(7, 3, 3)
    np.testing.assert_allclose(rows[:, :, 1:], rows[:, :1, 1:].repeat(3, axis=1), atol=1e-12)  # rows ∥ x
    g = fl.tip_pose((3, 3, 3), (th, th, th), P)
    rv = Rotation.from_matrix(g[:3, :3]).as_rotvec()
    np.testing.assert_allclose(rv, [3 * th, 0, 0], atol=1e-12)  # tip turned by the sum about x
    assert np.all(np.diff(rows[:, 1, 2]) >= -1e-12) and rows[-1, 1, 2] > 20  # rolls up towards +z
    # the tendon bends three identical creases equally
    st = fl.solve_displacement((3, 3, 3), 4.0, P)
    assert st.converged and not st.slack and not st.saturated
    np.testing.assert_allclose(st.angles, st.angles[0], atol=1e-8)
    assert st.angles[0] > 0


def test_fig1b_diagonal_axes_twist_out_of_plane():
    st = fl.solve_displacement((1, 1, 1), 3.0, P)
    assert st.converged and np.all(st.angles > 0.1)
    v = fl.vertices((1, 1, 1), st.angles, P)
    assert np.max(np.abs(v[:, 0] - fl.grid_vertices(P)[:, 0])) > 1.0  # vertices leave their x-planes
    tip_row = v[18:21]
    assert abs(tip_row[2, 2] - tip_row[0, 2]) > 2.0  # one edge of the tip above the other: twist
    rv = Rotation.from_matrix(fl.tip_pose((1, 1, 1), st.angles, P)[:3, :3]).as_rotvec()
    assert abs(rv[1]) > 0.3 * np.linalg.norm(rv)  # rotation about the long (y) axis
    # for comparison, the roll-up of Fig. 1a has no y component at all
    rv_a = Rotation.from_matrix(fl.tip_pose((3, 3, 3), st.angles, P)[:3, :3]).as_rotvec()
    assert abs(rv_a[1]) < 1e-12


def test_fig1c_middle_segment_stays_rigid():
    st = fl.solve_displacement((2, 0, 1), 2.0, P)
    assert st.converged and st.angles[0] < 0 < st.angles[2] and st.angles[1] == 0.0
    v = fl.vertices((2, 0, 1), st.angles, P)
    only_first = fl.vertices((2, 0, 0), st.angles, P)
    # rows 2–4 (the solid middle segment, proximal to joint 3) move with joint 1 alone
    mask3 = fl.distal_mask(P)[2, 0]
    rows = np.arange(6, 15)
    keep = rows[~mask3[rows]]
    np.testing.assert_allclose(v[keep], only_first[keep], atol=1e-12)
    assert np.linalg.norm(v[18] - only_first[18]) > 1.0  # (0, 60) lies distal to ω_3,1


def test_mirror_symmetry_swaps_the_diagonals():
    """x → 20 − x maps ω_1 to ω_2 and reverses rotations; ω_3 angles are unchanged."""
    rng = np.random.default_rng(3)
    swap = np.array([0, 2, 1, 3])
    perm = np.arange(21).reshape(7, 3)[:, ::-1].ravel()
    for _ in range(20):
        axes, ang = _random_selection(rng)
        m_axes = swap[axes]
        m_ang = np.where(axes == 3, ang, -ang)
        v = fl.vertices(axes, ang, P)
        vm = fl.vertices(m_axes, m_ang, P)
        mirrored = v[perm] * [-1, 1, 1] + [20, 0, 0]
        np.testing.assert_allclose(vm, mirrored, atol=1e-10)
    # the tendon lies in the mirror plane: its statics are mirror symmetric too
    a = fl.solve_displacement((1, 2, 3), 2.5, P)
    b = fl.solve_displacement((2, 1, 3), 2.5, P)
    np.testing.assert_allclose(b.angles, [-a.angles[0], -a.angles[1], a.angles[2]], atol=1e-8)
    assert a.tension == pytest.approx(b.tension, rel=1e-8)


def test_intermediate_frames_use_only_preceding_joints():
    axes, q = (1, 2, 3), np.array([0.3, -0.4, 0.5])
    f = fl.segment_frames(axes, q, P)
    np.testing.assert_allclose(f[0], fl.segment_frames(axes, q * 0, P)[0], atol=1e-12)  # base frame fixed
    v = fl.vertices(axes, q, P)
    np.testing.assert_allclose(f[:3, :3, 3], v[[4, 10, 16]], atol=1e-12)  # frames sit on the centres
    for j in range(3):
        dq = np.zeros(3)
        dq[j] = 0.2
        g = fl.segment_frames(axes, q + dq, P)
        for i in range(4):
            if i <= j:
                np.testing.assert_allclose(g[i], f[i], atol=1e-12)
            else:
                assert np.abs(g[i] - f[i]).max() > 1e-3
    # the tool frame is the full product of exponentials times g_ST(0)
    tw = fl.flat_twists(P)
    prod = np.eye(4)
    for i, a in enumerate(axes):
        prod = prod @ expm(_hat(tw[i, a - 1]) * q[i])
    g0 = np.eye(4)
    g0[:3, 3] = [10, 60, 0]
    np.testing.assert_allclose(f[3], prod @ g0, atol=1e-10)


# ------------------------------------------------------------------------------------------
# tendon


def test_tendon_moment_arms_at_the_flat_sheet():
    # transverse: the eyelet height; diagonal: height / √2, with the sign of ω
    h = P.tendon_height
    np.testing.assert_allclose(fl.tendon_jacobian((1, 2, 3), np.zeros(3), P), [-h / 2**0.5, h / 2**0.5, -h])
    assert fl.tendon_length_flat(P) == pytest.approx(float(fl.tendon_length((0, 0, 0), np.zeros(3), P)))


def test_tendon_derivatives_match_finite_differences():
    rng = np.random.default_rng(4)
    h = 1e-6
    for _ in range(15):
        axes, q = _random_selection(rng)
        on = np.array(axes) > 0
        g = fl.tendon_jacobian(axes, q, P)
        H = fl.tendon_hessian(axes, q, P)
        I3 = np.eye(3)
        fd = np.array([fl.tendon_length(axes, q + h * e, P) - fl.tendon_length(axes, q - h * e, P)
                       for e in I3]) / (2 * h)
        fdH = np.array([fl.tendon_jacobian(axes, q + h * e, P) - fl.tendon_jacobian(axes, q - h * e, P)
                        for e in I3]) / (2 * h)
        np.testing.assert_allclose(g, fd * on, atol=1e-7)
        np.testing.assert_allclose(H, fdH * np.outer(on, on), atol=1e-6)
        np.testing.assert_allclose(H, H.T, atol=1e-10)
        # the closed form (one span per crease) is the path through the PoE eyelets, whose
        # finite differences give the same derivatives
        def poe_length(qq, axes=axes):
            e = fl.eyelet_positions(axes, qq, P)
            return float(np.linalg.norm(np.diff(e, axis=0), axis=-1).sum())

        assert poe_length(q) == pytest.approx(float(fl.tendon_length(axes, q, P)), abs=1e-11)
        fd_poe = np.array([poe_length(q + h * e) - poe_length(q - h * e) for e in I3]) / (2 * h)
        np.testing.assert_allclose(g, fd_poe * on, atol=1e-7)


def test_each_crease_is_crossed_by_one_tendon_span():
    """The routing puts one eyelet on each side of every crease, so L(q) is a sum of one term
    per joint: the Hessian is diagonal, and a joint's moment arm ignores the other joints."""
    rng = np.random.default_rng(8)
    for _ in range(10):
        axes, q = _random_selection(rng)
        H = fl.tendon_hessian(axes, q, P)
        np.testing.assert_allclose(H - np.diag(np.diag(H)), 0.0, atol=1e-10)
        ref = fl.solidify(None, np.where(axes > 0, axes, 0), q)
        for i in np.flatnonzero(axes):
            alone = np.where(np.arange(3) == i, axes, 0)
            g_ref = fl.tendon_jacobian(alone, np.zeros(3), P, ref)[i]
            g_flat = fl.tendon_jacobian(alone, np.where(np.arange(3) == i, q, 0), P)[i]
            assert g_ref == pytest.approx(g_flat, abs=1e-10)


def test_small_tension_gives_the_linear_angle():
    f = 1e-3
    for axes, arm in [((3, 3, 3), 3.0), ((1, 1, 1), 3.0 / 2**0.5), ((2, 2, 2), -3.0 / 2**0.5)]:
        st = fl.solve_tension(axes, f, P)
        assert st.converged
        np.testing.assert_allclose(st.angles, f * arm / P.joint_stiffness, rtol=1e-3)


def test_tension_equilibrium_k_q_equals_jt_f():
    rng = np.random.default_rng(5)
    for _ in range(10):
        axes = np.array(ALL_AXES[rng.integers(1, 64)])
        f = rng.uniform(0.1, 15.0)
        st = fl.solve_tension(axes, f, P)
        assert st.converged and np.all(np.isfinite(st.angles))
        J = -fl.tendon_jacobian(axes, st.angles, P)
        np.testing.assert_allclose(P.joint_stiffness * st.angles, J * f, atol=1e-8)
        # a minimum, not a saddle: the Hessian of the potential is positive definite
        Hu = P.joint_stiffness * np.eye(3) + f * fl.tendon_hessian(axes, st.angles, P)
        on = axes > 0
        assert np.linalg.eigvalsh(Hu[np.ix_(on, on)])[0] > 0


def test_displacement_mode_satisfies_kkt_and_matches_tension_mode():
    for axes in [(3, 3, 3), (1, 0, 2), (2, 3, 1), (0, 0, 3)]:
        d = 1.5
        st = fl.solve_displacement(axes, d, P)
        assert st.converged and st.tension > 0 and not st.saturated
        assert st.tendon_displacement == pytest.approx(d, abs=1e-7)
        assert float(fl.tendon_length(axes, st.angles, P)) == pytest.approx(60.0 - d, abs=1e-7)
        J = fl.tendon_jacobian(axes, st.angles, P)
        np.testing.assert_allclose(P.joint_stiffness * st.angles + st.tension * J, 0.0, atol=1e-8)
        np.testing.assert_allclose(fl.solve_tension(axes, st.tension, P).angles, st.angles, atol=1e-7)


def test_kkt_fast_path_and_the_search_over_tension_agree(monkeypatch):
    cases = [((3, 3, 3), 3.0, None), ((1, 0, 2), 1.5, None), ((0, 3, 1), 2.0, LatticeReference((0, 3, 0), (0, 0.5, 0))),
             ((1, 1, 1), 20.0, None)]
    fast = [fl.solve_displacement(a, d, P, r) for a, d, r in cases]
    monkeypatch.setattr(fl, "_newton_kkt", lambda *args, **kw: None)
    slow = [fl.solve_displacement(a, d, P, r) for a, d, r in cases]
    for x, y in zip(fast, slow, strict=True):
        assert x.converged and y.converged and x.saturated == y.saturated
        np.testing.assert_allclose(x.angles, y.angles, atol=1e-7)
        assert x.tension == pytest.approx(y.tension, rel=1e-6)


def test_tendon_work_equals_stored_spring_energy():
    """Quasi-static and frictionless: ∫ f dd over the pull is the elastic energy stored."""
    axes = (1, 3, 2)
    ds = np.linspace(0.0, 3.0, 61)
    q, f_prev, work, tensions = None, None, 0.0, []
    for d in ds:
        st = fl.solve_displacement(axes, d, P, q0=q, tension0=f_prev)
        assert st.converged
        tensions.append(st.tension)
        q, f_prev = st.angles, st.tension
    tensions = np.array(tensions)
    work = float(np.sum(0.5 * (tensions[1:] + tensions[:-1]) * np.diff(ds)))
    energy = float(fl.spring_energy(axes, q, P))
    assert work == pytest.approx(energy, rel=2e-3)
    assert np.all(np.diff(tensions) > 0)  # a stiffening pull


def test_slack_tendon_and_stalled_actuator():
    st = fl.solve_displacement((3, 3, 3), 0.0, P)
    assert st.slack and st.tension == 0.0 and np.all(st.angles == 0)
    st = fl.solve_displacement((3, 3, 3), -2.0, P)
    assert st.slack and np.all(st.angles == 0)
    st = fl.solve_displacement((0, 0, 0), 1.0, P)  # all solid: nothing moves, the motor stalls
    assert st.saturated and np.all(st.angles == 0) and st.tendon_displacement == pytest.approx(0.0)
    st = fl.solve_displacement((1, 1, 1), 20.0, P)  # beyond what the lattice can shorten
    assert st.saturated and st.tension == P.tendon_force_max and st.converged
    assert 0 < st.tendon_displacement < 20.0
    stall = fl.solve_tension((1, 1, 1), P.tendon_force_max, P)
    np.testing.assert_allclose(st.angles, stall.angles, atol=1e-7)


@pytest.mark.parametrize("axes", [(0, 3, 3), (3, 0, 1), (2, 1, 0), (0, 0, 2)])
def test_solid_segments_never_bend(axes):
    for d in (0.5, 2.0, 50.0):
        st = fl.solve_displacement(axes, d, P)
        assert np.all(st.angles[np.array(axes) == 0] == 0.0)
    st = fl.solve_tension(axes, 100.0, P)
    assert np.all(st.angles[np.array(axes) == 0] == 0.0)


def test_solver_reports_non_convergence_without_nan():
    st = fl.solve_tension((1, 2, 3), 10.0, P, max_iter=1)
    assert not st.converged and st.residual > 1e-9 and np.all(np.isfinite(st.angles))
    st = fl.solve_displacement((1, 2, 3), 2.0, P, max_iter=1)
    assert not st.converged and np.all(np.isfinite(st.angles))


def test_bad_inputs_raise_clear_errors():
    with pytest.raises(ValueError, match="axes"):
        fl.vertices((4, 0, 0), np.zeros(3), P)
    with pytest.raises(ValueError, match="axes"):
        fl.vertices((1.5, 0, 0), np.zeros(3), P)
    with pytest.raises(ValueError, match="angles"):
        fl.vertices((1, 0, 0), (math.nan, 0, 0), P)
    with pytest.raises(ValueError, match="tension"):
        fl.solve_tension((1, 0, 0), -1.0, P)
    with pytest.raises(ValueError, match="power"):
        fl.heater_step(np.full(6, 25.0), np.zeros(6, bool), np.full(6, 1.2), 1.0, P)


# ------------------------------------------------------------------------------------------
# successive melting


def test_reference_geometry_is_the_forward_kinematics_of_the_committed_bends():
    ref = LatticeReference((3, 1, 2), (0.4, 0.3, -0.6))
    geo = fl.reference_geometry(ref, P)
    np.testing.assert_allclose(geo.vertices, fl.vertices(ref.axes, ref.bends, P), atol=1e-12)
    np.testing.assert_allclose(geo.frames, fl.segment_frames(ref.axes, ref.bends, P), atol=1e-12)
    # the transformed twists are still revolute twists through the (moved) segment centres
    for i in range(3):
        for a in range(3):
            w, v = geo.twists[i, a, 3:], geo.twists[i, a, :3]
            np.testing.assert_allclose(np.cross(w, geo.frames[i, :3, 3]) + v, 0, atol=1e-12)


def test_bending_from_a_solidified_reference_equals_one_bend_from_flat():
    """g_S(0) updated by solidification (Ad-transformed twists, moved vertices) gives the same
    shape as the flat product of exponentials with the angles of the same axes added."""
    rng = np.random.default_rng(6)
    for _ in range(40):
        axes1, ang1 = _random_selection(rng)
        ref = fl.solidify(None, axes1, ang1)
        axes2 = np.array(ALL_AXES[rng.integers(64)])
        axes2 = np.where((axes1 > 0) & (axes2 > 0), axes1, axes2)  # a bent segment keeps its axis
        ang2 = rng.uniform(-1, 1, 3)
        combined = np.where(axes2 > 0, axes2, axes1)
        total = np.where(axes1 > 0, ang1, 0) + np.where(axes2 > 0, ang2, 0)
        for fn in (fl.vertices, fl.tip_pose, fl.eyelet_positions, fl.tendon_length):
            np.testing.assert_allclose(fn(axes2, ang2, P, ref), fn(combined, total, P), atol=1e-9)


def test_a_bent_solid_segment_locks_its_other_axes():
    ref = fl.solidify(None, (3, 0, 0), (0.5, 0, 0))
    assert ref.axes == (3, 0, 0) and ref.bends == (0.5, 0.0, 0.0)
    with pytest.raises(ValueError, match="locked"):
        fl.vertices((1, 0, 0), (0.1, 0, 0), P, ref)
    np.testing.assert_array_equal(fl.effective_axes([1, 0, 1, 1, 0, 0], ref), [0, 3, 0])
    np.testing.assert_array_equal(fl.effective_axes([1, 1, 0, 0, 0, 0], ref), [3, 0, 0])
    back = fl.solidify(ref, (3, 0, 0), (-0.5, 0, 0))  # bent back to flat: free again
    assert back.is_flat


def _run(state, power, d, seconds):
    for _ in range(seconds):
        state = fl.step(state, power, d, 1.0, P)
    return state


def test_melt_bend_solidify_melt_another_keeps_the_first_bend():
    s = fl.initial_state(P)
    s = _run(s, [1, 1, 0, 0, 0, 0], 0.0, 9)  # melt segment 0 (both heaters: ω_1,3)
    np.testing.assert_array_equal(s.axes, [3, 0, 0])
    s = _run(s, [1, 1, 0, 0, 0, 0], 2.0, 2)  # pull
    b0 = s.angles[0]
    assert b0 > 0.3
    before = fl.vertices(s.axes, s.angles, P, s.reference)
    s = fl.step(s, np.zeros(6), 2.0, 1.0, P)
    while s.melted.any():
        s = fl.step(s, np.zeros(6), 2.0, 1.0, P)
    assert s.reference.axes == (3, 0, 0) and s.reference.bends[0] == pytest.approx(b0, abs=1e-9)
    np.testing.assert_allclose(fl.vertices(s.axes, s.angles, P, s.reference), before, atol=1e-9)
    s = _run(s, [0, 0, 0, 0, 1, 0], 2.0, 9)  # melt one diagonal of segment 2 (ω_3,1)
    s = _run(s, [0, 0, 0, 0, 1, 0], 3.0, 3)  # and pull further
    assert s.axes.tolist() == [0, 0, 1] and s.angles[2] > 0.3 and not s.statics.saturated
    assert s.reference.bends[0] == pytest.approx(b0, abs=1e-12)
    shape = fl.vertices(s.axes, s.angles, P, s.reference)
    np.testing.assert_allclose(shape[:9], before[:9], atol=1e-9)  # segment 0 exactly as it was
    np.testing.assert_allclose(shape, fl.vertices((3, 0, 1), (b0, 0, s.angles[2]), P), atol=1e-9)
    assert float(fl.tendon_length(s.axes, s.angles, P, s.reference)) == pytest.approx(57.0, abs=1e-6)


def test_remelted_segment_springs_back_when_the_tendon_is_released():
    s = _run(fl.initial_state(P), [0, 0, 1, 1, 0, 0], 0.0, 9)
    s = _run(s, [0, 0, 1, 1, 0, 0], 2.0, 2)
    s = _run(s, np.zeros(6), 2.0, 20)
    assert s.reference.axes == (0, 3, 0)
    s = _run(s, [0, 0, 1, 1, 0, 0], 0.0, 9)  # re-melt, tendon released: the silicone pulls back
    np.testing.assert_allclose(fl.vertices(s.axes, s.angles, P, s.reference), fl.grid_vertices(P), atol=1e-9)
    s = _run(s, np.zeros(6), 0.0, 20)
    assert s.reference.is_flat
    # a silicone without memory keeps the solidified shape as its new rest
    soft = dataclasses.replace(P, silicone_memory=0.0)
    ref = LatticeReference((0, 3, 0), (0.0, 0.6, 0.0))
    assert fl.solve_displacement((0, 3, 0), 0.0, soft, ref).angles[1] == 0.0


# ------------------------------------------------------------------------------------------
# the paper's statements on the heating sequence (§3.2)

CHANNEL = dataclasses.replace(P, tendon_routing="channel")
ALL_AT_ONCE = [(0, 1, 2)]
ORDERS = ([(0,), (1,), (2,)], [(2,), (1,), (0,)], [(1,), (0,), (2,)])


def _heat_in_sequence(params, mode, value, groups):
    """Melt the transverse axes of each group of segments (both heaters), then let them
    solidify, group after group, the tendon held at ``value`` (N or mm) throughout, through
    the full quasi-static :func:`fl.step`. Returns the tip bend (deg) and the final state."""
    s = fl.initial_state(params)
    for group in groups:
        power = np.zeros(6)
        for i in group:
            power[2 * i: 2 * i + 2] = 1.0
        for _ in range(10):
            s = fl.step(s, power, value, 1.0, params, mode)
        assert s.axes[list(group)].tolist() == [3] * len(group)
        while s.melted.any():
            s = fl.step(s, np.zeros(6), value, 1.0, params, mode)
    assert s.statics.converged
    normal_z = fl.tip_pose(s.axes, s.angles, params, s.reference)[2, 2]
    return math.degrees(math.acos(np.clip(normal_z, -1.0, 1.0))), s


@pytest.mark.parametrize("d", [2.0, 4.0])
def test_constant_displacement_heating_sequence_does_not_change_the_bend_in_a_channel(d):
    """Paper §3.2: with the tendon displacement held constant, "the bending behavior is not
    affected by the heating sequence". With the channel routing (constant moment arm h) every
    order gives the tip bend d/h; the first segment takes it all and the tendon is slack for the
    later ones."""
    together, s = _heat_in_sequence(CHANNEL, "displacement", d, ALL_AT_ONCE)
    assert together == pytest.approx(math.degrees(d / CHANNEL.tendon_height), abs=1e-6)
    np.testing.assert_allclose(s.reference.bends, d / CHANNEL.tendon_height / 3, atol=1e-9)
    for order in ORDERS:
        one_at_a_time, s = _heat_in_sequence(CHANNEL, "displacement", d, order)
        assert one_at_a_time == pytest.approx(together, abs=1e-6)
        assert s.reference.bends[order[0][0]] == pytest.approx(d / CHANNEL.tendon_height, abs=1e-9)


@pytest.mark.parametrize("d, together_deg, one_at_a_time_deg", [(2.0, 38.54, 42.85), (4.0, 79.53, 98.30)])
def test_constant_displacement_heating_sequence_changes_the_bend_with_eyelets(d, together_deg, one_at_a_time_deg):
    """The default routing does not reproduce that statement (the docstring's table): an
    eyelet standing off the sheet has the moment arm h·cos θ, so one crease taking the whole
    displacement bends further than three sharing it."""
    together, _ = _heat_in_sequence(P, "displacement", d, ALL_AT_ONCE)
    assert together == pytest.approx(together_deg, abs=0.01)
    for order in ORDERS:
        one_at_a_time, _ = _heat_in_sequence(P, "displacement", d, order)
        assert one_at_a_time == pytest.approx(one_at_a_time_deg, abs=0.01)


@pytest.mark.parametrize("params, bend_deg", [(P, 49.26), (CHANNEL, 51.57)], ids=["eyelets", "channel"])
@pytest.mark.parametrize("memory", [1.0, 0.0])
def test_constant_force_heating_sequence_does_not_change_the_bend(params, bend_deg, memory):
    """Paper §3.2: "with constant tendon force, greater bending of the lattice is achieved when
    joints are heated one-at-a-time". Not reproduced (the docstring says why): a frictionless
    tendon crossing each crease with one span makes each joint's equilibrium independent of
    the others, so every order gives the same bend — whatever the silicone's memory."""
    params = dataclasses.replace(params, silicone_memory=memory)
    together, s = _heat_in_sequence(params, "tension", 0.5, ALL_AT_ONCE)
    assert together == pytest.approx(bend_deg, abs=0.01)
    for order in ORDERS:
        one_at_a_time, s1 = _heat_in_sequence(params, "tension", 0.5, order)
        assert one_at_a_time == pytest.approx(together, abs=1e-6)
        np.testing.assert_allclose(s1.reference.bends, s.reference.bends, atol=1e-9)


def test_a_straight_tendon_couples_the_joints_the_other_way():
    """The docstring's argument: a tendon from the base eyelet straight to the tip (no eyelets
    between) couples the joints, but bending the others lengthens a joint's moment arm, so at
    constant force all at once bends more than one at a time (16.4° vs 14.5° at 0.1 N)."""
    from scipy.optimize import minimize

    k, f = P.joint_stiffness, 0.1

    def length(q):
        e = fl.eyelet_positions((3, 3, 3), q, P)
        return float(np.linalg.norm(e[-1] - e[0]))

    def equilibrium(free, q):
        def energy(x):
            qq = q.copy()
            qq[free] = x
            return 0.5 * k * float(np.sum(x * x)) + f * length(qq)

        x = minimize(energy, np.full(len(free), 0.05), method="BFGS", options={"gtol": 1e-10}).x
        q = q.copy()
        q[free] = x
        return q

    together = equilibrium([0, 1, 2], np.zeros(3))
    one_at_a_time = np.zeros(3)
    for i in range(3):
        one_at_a_time = equilibrium([i], one_at_a_time)
    assert math.degrees(together.sum()) == pytest.approx(16.4, abs=0.05)
    assert math.degrees(one_at_a_time.sum()) == pytest.approx(14.5, abs=0.05)


def test_channel_routing_has_a_constant_moment_arm():
    rng = np.random.default_rng(12)
    for _ in range(10):
        axes, q = _random_selection(rng)
        omx = fl.axis_directions()[np.clip(axes - 1, 0, 2), 0]
        arm = np.where(axes > 0, CHANNEL.tendon_height * omx, 0.0)
        np.testing.assert_allclose(fl.tendon_jacobian(axes, q, CHANNEL), -arm, atol=1e-12)
        np.testing.assert_allclose(fl.tendon_hessian(axes, q, CHANNEL), 0.0, atol=1e-12)
        L = fl.tendon_length(axes, q, CHANNEL)
        assert float(L) == pytest.approx(60.0 - float(np.sum(arm * q)), abs=1e-9)
        f = rng.uniform(0.1, 5.0)
        st = fl.solve_tension(axes, f, CHANNEL)
        assert st.converged
        np.testing.assert_allclose(st.angles, f * arm / CHANNEL.joint_stiffness, atol=1e-9)
        if np.any(arm != 0):
            sd = fl.solve_displacement(axes, 1.5, CHANNEL)
            assert sd.converged and not sd.slack
            assert sd.tendon_displacement == pytest.approx(1.5, abs=1e-7)
    with pytest.raises(ValueError, match="tendon_routing"):
        dataclasses.replace(P, tendon_routing="pulleys")
    from cj_envs.models._params import stack_params

    with pytest.raises(ValueError, match="one tendon_routing"):
        fl.solve_tension(np.full((2, 3), 3), 1.0, stack_params([P, CHANNEL]))


# ------------------------------------------------------------------------------------------
# heater zones


def _time_to(cond, T0, melted0, power, dt=0.01, t_max=200.0):
    T, m = np.array([T0]), np.array([melted0])
    t = 0.0
    while t < t_max:
        T, m = fl.heater_step(T, m, np.array([power]), dt, P)
        t += dt
        if cond(T[0], m[0]):
            return t
    return math.inf


def test_zone_melts_after_tau_heat_at_full_power_and_solidifies_on_cooling():
    t_melt = _time_to(lambda T, m: m, 25.0, False, 1.0)
    assert t_melt == pytest.approx(P.tau_heat, abs=0.02)
    expected = P.tau_cool * math.log((P.T_full - P.T_ambient) / (P.T_solidify - P.T_ambient))
    t_solid = _time_to(lambda T, m: not m, P.T_full, True, 0.0)
    assert t_solid == pytest.approx(expected, abs=0.02)
    assert _time_to(lambda T, m: m, 25.0, False, 0.5) == math.inf  # half power: steady 54 °C, never melts


def test_hysteresis_band_keeps_the_phase():
    T = np.full(2, 58.0)
    _, m = fl.heater_step(T, np.array([True, False]), np.full(2, 0.6), 0.1, P)
    np.testing.assert_array_equal(m, [True, False])


def test_thermal_update_is_exact_and_bounded():
    T0, m0, u = np.array([25.0, 70.0, 60.0]), np.array([False, True, True]), np.array([1.0, 0.0, 0.3])
    T2, m2 = fl.heater_step(T0, m0, u, 2.0, P)
    T1, m1 = fl.heater_step(*fl.heater_step(T0, m0, u, 1.0, P), u, 1.0, P)
    np.testing.assert_allclose(T2, T1, rtol=1e-13)
    np.testing.assert_array_equal(m2, m1)
    T = np.full(6, 25.0)
    m = np.zeros(6, bool)
    rng = np.random.default_rng(7)
    for _ in range(300):
        T, m = fl.heater_step(T, m, rng.uniform(0, 1, 6), 0.5, P)
        assert np.all((T >= P.T_ambient - 1e-12) & (T <= P.T_full + 1e-12))


def test_heater_combinations_select_the_nine_axes():
    assert fl.heater_axes([1, 0, 0, 1, 1, 1]).tolist() == [1, 2, 3]
    assert fl.heater_axes([0, 0, 0, 0, 0, 0]).tolist() == [0, 0, 0]
    combos = {tuple(fl.heater_axes(m)) for m in itertools.product([0, 1], repeat=6)}
    assert len(combos) == 64  # every selection of the 4 states per segment is reachable
