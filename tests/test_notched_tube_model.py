"""Physics of the notched NiTi tube model (MODELS.md §N): beams, friction, hysteresis."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import simpson, solve_ivp

from cj_envs.models import notched_tube as nt

P0 = nt.NotchedTubeParams(gravity_accel=0.0)  # the paper's model: no weight (tested on its own below)
L, EI = P0.beam_length, P0.EI
EI6 = nt.NotchedTubeParams(beam_thickness=0.6).EI  # the load grid below was sized for this beam
G = nt.STANDARD_GRAVITY


# ------------------------------------------------------------------------------------------
# eq. (1) and the parameters
# ------------------------------------------------------------------------------------------


def test_section_inertia_matches_strip_integral_and_models_md():
    # eq. (1) against a direct quadrature of ∫ y² dA over the annulus cut to |y| <= h/2
    h, r1, r2 = 0.6, 4.4, 5.0
    y = np.linspace(-h / 2, h / 2, 20001)
    width = 2 * (np.sqrt(r2**2 - y**2) - np.sqrt(r1**2 - y**2))
    direct = simpson(y**2 * width, x=y)
    assert nt.section_inertia(h, r1, r2) == pytest.approx(direct, rel=1e-9)
    assert nt.section_inertia(h, r1, r2) == pytest.approx(0.0216, rel=2e-3)  # MODELS.md
    # thin strip: two rectangles (r2 − r1) × h → 2 (r2 − r1) h³/12
    assert nt.section_inertia(0.01, r1, r2) == pytest.approx(2 * 0.6 * 0.01**3 / 12, rel=1e-3)
    # batched, monotone in h
    hs = np.linspace(0.2, 1.0, 5)
    assert np.all(np.diff(nt.section_inertia(hs, r1, r2)) > 0)


def test_section_inertia_rejects_bad_geometry():
    with pytest.raises(ValueError, match="h < 2"):
        nt.section_inertia(9.0, 4.4, 5.0)
    with pytest.raises(ValueError, match="r1 < r2"):
        nt.section_inertia(0.6, 5.0, 4.4)


def test_params_defaults_and_validation():
    assert P0.tube_length == 142.0 and P0.outer_radius == 5.0 and P0.inner_radius == 4.4
    assert P0.mu == 0.3117
    assert nt.NotchedTubeParams().gravity_accel == 9.81 and P0.beam_thickness == 0.5
    with pytest.raises(ValueError, match="gravity_direction"):
        nt.NotchedTubeParams(gravity_direction=(0.0, 0.0, 0.0))
    assert P0.notched_length == pytest.approx(69.0)  # MODELS.md
    assert P0.base_length == pytest.approx(70.0)
    with pytest.raises(ValueError, match="E"):
        nt.NotchedTubeParams(E=-1.0)
    with pytest.raises(ValueError, match="mu"):
        dataclasses.replace(P0, mu=-0.1)
    with pytest.raises(ValueError, match="inner_radius"):
        nt.NotchedTubeParams(inner_radius=5.5)
    with pytest.raises(ValueError, match="wire_anchor_rings"):
        nt.NotchedTubeParams(wire_anchor_rings=(1, 2, 1, 13))
    with pytest.raises(ValueError, match="tube_length"):
        nt.NotchedTubeParams(n_beams=30)
    groups = nt.NotchedTubeParams.RANDOMIZATION_GROUPS
    assert groups == {"friction": ("mu",), "modulus": ("E",), "masses": ("tube_density",)}
    fields = {f.name for f in dataclasses.fields(P0)}
    assert all(name in fields for names in groups.values() for name in names)


# ------------------------------------------------------------------------------------------
# the large-deflection cantilever: CEIS against the elastica, and exact limits
# ------------------------------------------------------------------------------------------


def _load_grid():
    f = np.array([-400.0, -60.0, 0.0, 25.0, 300.0])
    m = np.array([-500.0, 0.0, 80.0, 1500.0])
    fx, fy, mo = np.meshgrid(f, f, m, indexing="ij")
    return fx.ravel(), fy.ravel(), mo.ravel()


def test_ceis_agrees_with_elastica_on_a_grid_of_loads():
    fx, fy, mo = _load_grid()
    c = nt.large_deflection_cantilever(L, EI6, fx, fy, mo)
    e = nt.large_deflection_cantilever(L, EI6, fx, fy, mo, method="elastica")
    assert c.converged.all() and e.converged.all()
    for a, b in zip(c, e, strict=True):  # x_tip, y_tip, tip_angle
        # 1e-6 relative; values that are zero by symmetry compared at 1e-9 of L (or 1e-9 rad)
        assert np.all(np.abs(a - b) <= 1e-6 * np.maximum(np.abs(b), 1e-3)), np.abs(a - b).max()
    # the grid visits both families of Fig. 4 and large rotations
    assert (c.inflection_points == 0).any() and (c.inflection_points >= 1).any()
    np.testing.assert_array_equal(c.inflection_points, e.inflection_points)
    assert np.abs(c.tip_angle).max() > 2.0


def test_pure_end_moment_gives_a_circular_arc_exactly():
    m = np.array([-3000.0, -1.0, 1e-6, 10.0, 800.0, 3000.0])  # up to a tip rotation of ~7 rad
    x, y, th = nt.large_deflection_cantilever(L, EI, 0.0, 0.0, m)
    kappa = m / EI
    np.testing.assert_allclose(th, kappa * L, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(x, np.sin(kappa * L) / kappa, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(y, 2 * np.sin(kappa * L / 2) ** 2 / kappa, rtol=1e-12, atol=1e-14)


def test_small_loads_tend_to_linear_beam_theory():
    for fy, m in [(1e-3, 0.0), (0.0, 1e-3), (-2e-3, 3e-3)]:
        big = nt.large_deflection_cantilever(L, EI, 0.0, fy, m)
        lin = nt.large_deflection_cantilever(L, EI, 0.0, fy, m, method="linear")
        assert float(big.y_tip) == pytest.approx(float(lin.y_tip), rel=1e-6)
        assert float(big.tip_angle) == pytest.approx(float(lin.tip_angle), rel=1e-6)
        assert float(big.x_tip) == pytest.approx(L, rel=1e-9)
    # and they part at the loads of the tube (1.5 kg on a 4 mm arm): > 1 % on the angle
    big = nt.large_deflection_cantilever(L, EI, -14.7, 0.0, 14.7 * 4.0)
    lin = nt.large_deflection_cantilever(L, EI, -14.7, 0.0, 14.7 * 4.0, method="linear")
    assert abs(float(big.tip_angle) / float(lin.tip_angle) - 1.0) > 0.01


def test_mirror_symmetry():
    fx, fy, mo = _load_grid()
    a = nt.large_deflection_cantilever(L, EI6, fx, fy, mo)
    b = nt.large_deflection_cantilever(L, EI6, fx, -fy, -mo)
    np.testing.assert_allclose(b.x_tip, a.x_tip, atol=1e-12)
    np.testing.assert_allclose(b.y_tip, -a.y_tip, atol=1e-12)
    np.testing.assert_allclose(b.tip_angle, -a.tip_angle, atol=1e-12)


def test_beam_column_amplification_under_compression():
    # small transverse Q with axial compression P: δ = (Q/P)(tan kL / k − L), k = √(P/EI)
    p_cr = math.pi**2 * EI / (4 * L**2)
    for frac in (0.3, 0.7, 0.95):
        P, Q = frac * p_cr, 1e-4
        k = math.sqrt(P / EI)
        delta = Q / P * (math.tan(k * L) / k - L)
        sol = nt.large_deflection_cantilever(L, EI, -P, Q, 0.0)
        assert float(sol.y_tip) == pytest.approx(delta, rel=1e-5)
    # straight under pure compression below buckling, and under pure tension
    for fx in (-0.9 * p_cr, 500.0):
        x, y, th = nt.large_deflection_cantilever(L, EI, fx, 0.0, 0.0)
        assert float(x) == pytest.approx(L, abs=1e-14) and abs(float(y)) < 1e-14 and abs(float(th)) < 1e-14


def test_work_of_the_end_load_equals_strain_energy():
    # dead loads are conservative: ∫ (f·dr_tip + M dθ_tip) along a proportional load path
    # equals ∫ EI θ'²/2 ds of the final shape (computed independently by the ODE)
    fx, fy, m = -120.0, 250.0, 300.0
    lam = np.linspace(0.0, 1.0, 201)
    x, y, th = nt.large_deflection_cantilever(L, EI, lam * fx, lam * fy, lam * m)
    work = simpson(lam * fx, x=x) + simpson(lam * fy, x=y) + simpson(lam * m, x=th)
    k0 = float(nt.large_deflection_cantilever(L, EI, fx, fy, m).base_curvature)

    def rhs(_s, z):
        return [z[1], (fx * np.sin(z[0]) - fy * np.cos(z[0])) / EI, 0.5 * EI * z[1] ** 2]

    energy = solve_ivp(rhs, (0, L), [0.0, k0, 0.0], method="DOP853", rtol=1e-12, atol=1e-14).y[2, -1]
    assert work == pytest.approx(energy, rel=1e-7)


def test_cantilever_input_validation_and_warm_start():
    with pytest.raises(ValueError, match="method"):
        nt.large_deflection_cantilever(L, EI, 1.0, 0.0, 0.0, method="fem")
    with pytest.raises(ValueError, match="EI"):
        nt.large_deflection_cantilever(L, -EI, 1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="fy"):
        nt.large_deflection_cantilever(L, EI, 1.0, np.nan, 0.0)
    cold = nt.large_deflection_cantilever(L, EI, -30.0, 200.0, 400.0)
    warm = nt.large_deflection_cantilever(L, EI, -30.0, 200.0, 400.0, base_curvature_guess=cold.base_curvature)
    assert float(warm.tip_angle) == pytest.approx(float(cold.tip_angle), rel=1e-12)
    assert cold.x_tip.shape == () and np.isfinite(cold.residual)


# ------------------------------------------------------------------------------------------
# eq. (8), eq. (12)
# ------------------------------------------------------------------------------------------


def test_corner_ratio_limits():
    a = np.linspace(0.0, 1.0, 11)
    np.testing.assert_allclose(nt.corner_ratio(a, 0.0), 1.0)
    r = nt.corner_ratio(a, 0.3)
    np.testing.assert_allclose(r * nt.corner_ratio(a, 0.3, deforming=False), 1.0)
    assert np.all(np.diff(r) > 0)
    # small angles: the capstan law e^{μα}
    assert nt.corner_ratio(1e-3, 0.3) == pytest.approx(math.exp(0.3e-3), rel=1e-9)
    # beyond cot(α/2) = μ the edge self-locks
    assert nt.corner_ratio(2 * math.atan(1 / 0.3) + 0.01, 0.3) == math.inf
    t = nt.tension_transfer(10.0, 0.2, 0.1, 0.3)
    assert t == pytest.approx(10.0 * nt.corner_ratio(0.2, 0.3) * nt.corner_ratio(0.1, 0.3))


def test_friction_coefficient_inverts_the_critical_state():
    mu, a1, a2 = 0.3117, np.array([0.3, 0.8, 1.2]), np.array([0.5, 0.4, 1.0])
    m1 = np.array([0.1, 0.2, 0.5])
    m2 = m1 * nt.corner_ratio(a1, mu) * nt.corner_ratio(a2, mu)  # m2 heavier, as in eq. (12)
    np.testing.assert_allclose(nt.friction_coefficient(m1, m2, a1, a2), mu, rtol=1e-12)
    np.testing.assert_allclose(nt.friction_coefficient(m2, m1, a1, a2), mu, rtol=1e-12)  # symmetric

    # the printed form of eq. (12), evaluated literally, gives the same root
    s = np.sin(0.5 * (a1 + a2))
    printed = (-(m1 + m2) * s + np.sqrt((m1 + m2) ** 2 * s**2 - (m1 - m2) ** 2 * np.sin(a1) * np.sin(a2))) / (
        2 * (m1 - m2) * np.sin(a1 / 2) * np.sin(a2 / 2))
    np.testing.assert_allclose(printed, mu, rtol=1e-9)
    assert nt.friction_coefficient(0.3, 0.3, 0.5, 0.5) == 0.0
    with pytest.raises(ValueError, match="alpha1"):
        nt.friction_coefficient(0.1, 0.2, 0.0, 0.5)


# ------------------------------------------------------------------------------------------
# the tube
# ------------------------------------------------------------------------------------------


def _pull(tx=0.0, ty=0.0, tmx=0.0, tmy=0.0):
    return np.array([tx, ty, tmx, tmy])


def test_full_load_bends_one_plane_without_friction():
    # MODELS.md's layout (h = 0.6 mm): "≈ 0.8 rad before friction"; ours (h = 0.5 mm): ≈ 1.42 rad
    s6 = nt.solve_statics(_pull(1.5 * G), dataclasses.replace(P0, mu=0.0, beam_thickness=0.6))
    assert s6.bending_angles[0] == pytest.approx(0.8, abs=0.05)
    s = nt.solve_statics(_pull(1.5 * G), dataclasses.replace(P0, mu=0.0))
    assert s.converged
    bend_xz, bend_yz = s.bending_angles
    assert bend_xz == pytest.approx(1.42, abs=0.03)
    assert abs(bend_yz) < 1e-12
    assert abs(s.tip_position[1]) < 1e-9 and s.tip_position[0] > 20.0
    # no friction: the tension is the pull in every segment of the +x wire
    np.testing.assert_allclose(s.segment_tension[0], 1.5 * G, rtol=1e-12)
    assert np.all(s.segment_tension[1:] == 0.0)


def test_small_pull_matches_linear_theory_and_straight_at_zero():
    s0 = nt.solve_statics(_pull(), P0)
    np.testing.assert_allclose(s0.tip_position, [0, 0, P0.tube_length], atol=1e-12)
    T = 1e-3
    s = nt.solve_statics(_pull(T), dataclasses.replace(P0, mu=0.0))
    # each of the six x–z beams turns by T·r·L/EI (moment T·r about its tip)
    assert s.bending_angles[0] == pytest.approx(6 * T * P0.wire_radius * L / EI, rel=1e-4)


def test_work_of_the_pulls_equals_strain_energy_without_friction():
    p = dataclasses.replace(P0, mu=0.0)
    pulls = np.linspace(0.0, 18.0, 121)
    state, short = None, []
    for t in pulls:
        state = nt.solve_statics(_pull(t, 0.4 * t), p, state)
        short.append(state.wire_shortening)
    short = np.array(short)
    work = simpson(pulls, x=short[:, 0]) + simpson(0.4 * pulls, x=short[:, 1])
    energy = 0.0
    for (fa, ft, _m), k0 in zip(state.beam_loads, state.base_curvature, strict=True):
        def rhs(_s, z, fa=fa, ft=ft):
            return [z[1], (fa * np.sin(z[0]) - ft * np.cos(z[0])) / EI, 0.5 * EI * z[1] ** 2]

        energy += solve_ivp(rhs, (0, L), [0.0, k0, 0.0], method="DOP853", rtol=1e-12, atol=1e-14).y[2, -1]
    assert work == pytest.approx(energy, rel=1e-6)


def test_beam_deflections_match_the_elastica_under_the_solved_loads():
    s = nt.solve_statics(_pull(12.0, 7.0), P0)
    fa, ft, m = s.beam_loads.T
    e = nt.large_deflection_cantilever(L, EI, fa, ft, m, method="elastica")
    for got, ref in zip(s.beam_deflection.T, e, strict=True):
        assert np.all(np.abs(got - ref) <= 1e-6 * np.maximum(np.abs(ref), 1e-3))
    # the loads are those of the segment tensions at the converged geometry (a true fixed point)
    again = nt.solve_statics(_pull(12.0, 7.0), P0, s)
    np.testing.assert_allclose(again.beam_loads, s.beam_loads, atol=1e-8)
    assert again.iterations <= 2


def test_mirror_and_batched():
    p = P0
    a = nt.solve_statics(_pull(10.0), p)
    b = nt.solve_statics(_pull(0.0, 0.0, 10.0), p)
    np.testing.assert_allclose(b.tip_position * [-1, 1, 1], a.tip_position, atol=1e-9)
    c = nt.solve_statics(_pull(0.0, 10.0), p)
    d = nt.solve_statics(_pull(0.0, 0.0, 0.0, 10.0), p)
    np.testing.assert_allclose(d.tip_position * [1, -1, 1], c.tip_position, atol=1e-9)
    pulls = np.array([[[10.0, 0, 0, 0], [0, 10.0, 0, 0]], [[0, 0, 10.0, 0], [3.0, 4.0, 0, 0]]])
    batch = nt.solve_statics(pulls, p)
    assert batch.tip_pose.shape == (2, 2, 4, 4) and batch.converged.all()
    np.testing.assert_allclose(batch.tip_position[0, 0], a.tip_position, atol=1e-9)
    np.testing.assert_allclose(batch.tip_position[1, 0], b.tip_position, atol=1e-9)
    # the tip frame is a rotation
    R = batch.tip_pose[..., :3, :3]
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)


def test_tension_falls_toward_the_tip_while_deforming_and_rises_while_returning():
    up = nt.solve_statics(_pull(14.0), P0, branch="deforming")
    down = nt.solve_statics(_pull(14.0), P0, branch="returning")
    t_up, t_down = up.segment_tension[0], down.segment_tension[0]  # +x wire, from tip to base
    assert np.all(np.diff(t_up) >= 0) and t_up[0] < 0.85 * 14.0
    assert np.all(np.diff(t_down) <= 0) and t_down[0] > 14.0 / 0.85
    # hence less bending on the way up than on the way down, for the same pull
    assert up.bending_angles[0] < down.bending_angles[0]
    # from rest, the hysteretic model pulls up along the deforming branch exactly
    rest = nt.solve_statics(_pull(14.0), P0)
    np.testing.assert_allclose(rest.tip_position, up.tip_position, atol=1e-9)
    assert np.all(rest.slip[0] == 1)


def test_hysteresis_loop_widens_with_mu_and_vanishes_without_friction():
    areas, gaps = [], []
    for mu in (0.0, 0.1, 0.2, 0.3117, 0.45):
        loop = nt.hysteresis_loop(dataclasses.replace(P0, mu=mu), max_mass=1.5, step=0.1)
        assert loop.converged.all()
        assert loop.masses.size == 31 and loop.masses.max() == pytest.approx(1.5)
        m, up, down = loop.branches()
        areas.append(loop.area())
        gaps.append(np.abs(down[:, 0] - up[:, 0]).max())
        if mu > 0:
            # the same pull gives a different tip when returning: further bent on the way down
            assert np.all(down[1:-1, 0] > up[1:-1, 0])
    assert areas[0] < 1e-8 and gaps[0] < 1e-8
    assert np.all(np.diff(areas) > 0) and np.all(np.diff(gaps) > 0)
    assert gaps[3] > 1.0  # mm, at the paper's μ


def test_release_sticks_first_then_slides_on_the_returning_branch():
    state = nt.solve_statics(_pull(1.5 * G), P0)
    top = state.tip_position.copy()
    state = nt.solve_statics(_pull(1.48 * G), P0, state)
    # a small release: friction holds the distal segments, the tip barely moves
    assert (state.slip[0] == 0).any()
    assert np.linalg.norm(state.tip_position - top) < 0.1
    for mass in np.arange(1.4, 0.0, -0.1):
        state = nt.solve_statics(_pull(mass * G), P0, state)
        if np.all(state.slip[0] == -1):
            ret = nt.solve_statics(_pull(mass * G), P0, branch="returning")
            np.testing.assert_allclose(state.tip_position, ret.tip_position, atol=1e-8)
            break
    else:
        pytest.fail("the release never reached the returning branch")


def test_statics_input_validation():
    with pytest.raises(ValueError, match="wire_pull"):
        nt.solve_statics([1.0, 2.0], P0)
    with pytest.raises(ValueError, match="wire_pull"):
        nt.solve_statics(_pull(-1.0), P0)
    with pytest.raises(ValueError, match="branch"):
        nt.solve_statics(_pull(1.0), P0, branch="sticky")
    s = nt.solve_statics(_pull(1.0), P0)
    with pytest.raises(ValueError, match="previous"):
        nt.solve_statics(np.zeros((2, 4)), P0, s)


def test_non_convergence_is_reported_not_nan():
    s = nt.solve_statics(_pull(14.0, 9.0), P0, max_iter=2)
    assert not s.converged and np.isfinite(s.residual) and s.residual > 1e-10
    assert np.all(np.isfinite(s.tip_pose))


def test_beam_transform_is_eq5_in_the_beam_plane():
    T1 = nt.beam_transform(2.9, 0.3, 0.2, 1)  # odd: x–z plane
    np.testing.assert_allclose(T1[:3, 3], [0.3, 0.0, 2.9])
    np.testing.assert_allclose(T1[:3, 2], [math.sin(0.2), 0.0, math.cos(0.2)], atol=1e-15)
    T2 = nt.beam_transform(2.9, 0.3, 0.2, 2)  # even: y–z plane
    np.testing.assert_allclose(T2[:3, 3], [0.0, 0.3, 2.9])
    np.testing.assert_allclose(T2[:3, 2], [0.0, math.sin(0.2), math.cos(0.2)], atol=1e-15)
    # the 2D block of eq. (5) in (axis, transverse) coordinates
    np.testing.assert_allclose(T1[[2, 0]][:, [2, 0]], [[math.cos(0.2), -math.sin(0.2)],
                                                       [math.sin(0.2), math.cos(0.2)]], atol=1e-15)


# ------------------------------------------------------------------------------------------
# what the paper states (the model docstring's "What the model reproduces from the paper")
# ------------------------------------------------------------------------------------------


def _beam_deflection_ratios(params, mass=1.5):
    """b_i / L_i of every beam, and the same from linear beam theory under the same end loads,
    for the paper's load hung on the +x wire, pulled from rest."""
    s = nt.solve_statics(_pull(mass * G), params)
    assert s.converged
    fa, ft, m = s.beam_loads.T
    lin = nt.large_deflection_cantilever(params.beam_length, params.EI, fa, ft, m, method="linear")
    return s.beam_deflection[:, 1] / params.beam_length, lin.y_tip / params.beam_length, s


def test_paper_some_beams_deflect_more_than_10_percent_of_their_length_at_1p5_kg():
    # §3: "The deflection of some flexible beams exceeds 10% of the beam length"
    ratio, linear, s = _beam_deflection_ratios(P0)
    assert ratio.max() > 0.10 and np.count_nonzero(ratio > 0.10) >= 2  # "some": beams 11 and 9
    # the regime where linear beam theory fails: it misses the largest deflection by > 5 %
    i = int(np.argmax(ratio))
    assert abs(linear[i] / ratio[i] - 1.0) > 0.05
    # and the beam stays elastic: surface strain κ·h/2 < 2 % (NiTi recovers ~6 %)
    kappa = np.maximum(np.abs(s.base_curvature), np.abs(s.beam_loads[:, 2]) / P0.EI)
    assert kappa.max() * P0.beam_thickness / 2 < 0.02
    # MODELS.md's first guess (h = 0.6 mm) stays below the paper's regime: why the layout changed
    ratio6, _, _ = _beam_deflection_ratios(dataclasses.replace(P0, beam_thickness=0.6))
    assert 0.06 < ratio6.max() < 0.07


def test_paper_friction_and_dimensions():
    assert (P0.tube_length, 2 * P0.outer_radius, 2 * P0.inner_radius, P0.mu) == (142.0, 10.0, 8.8, 0.3117)
    loop = nt.hysteresis_loop(P0, max_mass=1.5, step=0.1)  # §4.2: 0 → 1.5 kg by 0.1 kg
    assert loop.masses.size == 31 and loop.converged.all()


# ------------------------------------------------------------------------------------------
# the solver: closed-form Newton slope and tangent, quasi-Newton across the chain
# ------------------------------------------------------------------------------------------


def test_closed_form_slope_and_tangent_match_finite_differences():
    rng = np.random.default_rng(1)
    n = 3000
    fx, fy, ks = rng.uniform(-400, 300, n), rng.uniform(-300, 300, n), rng.uniform(-1.0, 1.0, n)
    near = rng.random(n) < 0.3  # the tube's loads: compression, small transverse force and curvature
    fx[near], fy[near], ks[near] = -rng.uniform(0, 20, near.sum()), rng.uniform(-2, 2, near.sum()), rng.uniform(
        -0.1, 0.1, near.sum())
    fx[:8], fy[:8], ks[:8] = [0, -10, 10, 0, -10, -10, 10, 0], 0.0, [0, 0, 0, 0.1, 0.2, 1e-9, 1e-9, 1e-9]
    f, _c, _s, s0, c0 = nt._force_frame(fx, fy)
    k, Ls = np.sqrt(f / EI), np.full(n, L)
    out = nt._ceis_tip(ks, Ls, k, s0, c0)
    h = 1e-6 * (np.abs(ks) + 1 / L)
    up, dn = nt._ceis_tip(ks + h, Ls, k, s0, c0), nt._ceis_tip(ks - h, Ls, k, s0, c0)
    assert (out[4] > 0).any() and (4 * k * k * c0 * c0 < ks * ks).any()  # both families of Fig. 4
    for got, value in ((5, 3), (6, 0), (7, 1), (8, 2)):  # d(κ_L, ξ, ζ, θ_L)/dκ_s
        fd = (up[value] - dn[value]) / (2 * h)
        assert np.all(np.isfinite(out[got]))
        assert np.all(np.abs(out[got] - fd) <= 1e-5 * np.maximum(np.abs(fd), 1e-2)), got


def test_accelerated_solver_equals_plain_sweeps_on_a_loop_and_random_actuations():
    tol = 1e-10
    for params in (P0, nt.NotchedTubeParams()):  # without and with the tube's weight
        rng = np.random.default_rng(7)
        masses = np.concatenate([np.arange(16) * 0.1, np.arange(14, -1, -1) * 0.1])
        pulls = [_pull(m * G) for m in masses] + [rng.uniform(0, 15, 4) * (rng.random(4) < 0.6) for _ in range(25)]
        fast = slow = None
        iters_fast, iters_slow = [], []
        for pull in pulls:
            fast = nt.solve_statics(pull, params, fast, tol=tol)
            slow = nt.solve_statics(pull, params, slow, tol=tol, accelerate=False)
            assert fast.converged and slow.converged
            np.testing.assert_allclose(fast.tip_position, slow.tip_position, rtol=0, atol=1e-7)
            # (the tensions carry the friction state; ``slip`` itself flips on a cone's edge)
            np.testing.assert_allclose(fast.segment_tension, slow.segment_tension, rtol=0, atol=1e-7)
            iters_fast.append(fast.iterations)
            iters_slow.append(slow.iterations)
        assert np.median(iters_fast) < np.median(iters_slow)


# ------------------------------------------------------------------------------------------
# tip force and gravity
# ------------------------------------------------------------------------------------------


def _linear_tip_displacement(params, beams, point_loads):
    """Tip displacement (mm, along e_t of ``beams``) of the straight tube by linear beam theory
    under transverse point loads [(z mm, F N along e_t)], the beams ``beams`` (indices) bending."""
    tl, rl, bl = params.tube_length, params.ring_length, params.beam_length
    out = 0.0
    for g in beams:
        zc = tl - (g + 1) * rl - g * bl  # the beam's tip (proximal face of ring g+1)
        F = sum(f for z, f in point_loads if z > zc)
        M = sum(f * (z - zc) for z, f in point_loads if z > zc)
        theta = (M * bl + F * bl**2 / 2) / params.EI
        b = (M * bl**2 / 2 + F * bl**3 / 3) / params.EI
        out += b + theta * (tl - zc)
    return out


def test_small_tip_force_matches_linear_beam_theory():
    F = 0.05
    s = nt.solve_statics(_pull(), P0, tip_force=[F, 0.0, 0.0])
    assert s.converged
    expected = _linear_tip_displacement(P0, range(0, P0.n_beams, 2), [(P0.tube_length, F)])
    assert s.tip_position[0] == pytest.approx(expected, rel=2e-3)
    assert abs(s.tip_position[1]) < 1e-12
    # batched, per element, and a force along −x mirrors it
    both = nt.solve_statics(np.zeros((2, 4)), P0, tip_force=[[F, 0, 0], [-F, 0, 0]])
    np.testing.assert_allclose(both.tip_position[0], s.tip_position, atol=1e-12)
    np.testing.assert_allclose(both.tip_position[1] * [-1, 1, 1], s.tip_position, atol=1e-12)
    with pytest.raises(ValueError, match="tip_force"):
        nt.solve_statics(_pull(), P0, tip_force=[1.0, 0.0])


def test_the_tubes_weight_droops_it_as_linear_theory_says_and_a_payload_is_a_tip_force():
    p = nt.NotchedTubeParams()  # gravity on, along −y
    s = nt.solve_statics(_pull(), p)
    assert s.converged
    g = p.gravity_accel * 1e-3
    tl, rl, bl = p.tube_length, p.ring_length, p.beam_length
    weights = [(tl - j * (rl + bl) - rl / 2, -(p.ring_mass + p.beam_mass) * g) for j in range(p.n_beams)]
    expected = _linear_tip_displacement(p, range(1, p.n_beams, 2), weights)
    assert s.tip_position[1] == pytest.approx(expected, rel=1e-2)
    assert -1.0 < s.tip_position[1] < -0.7  # mm: as large as the paper's mean tip error (0.597 mm)
    assert abs(s.tip_position[0]) < 1e-12
    # a payload of m grams is the tip force m·g along gravity
    light = dataclasses.replace(p, tube_density=0.0)
    a = nt.solve_statics(_pull(5.0), dataclasses.replace(light, payload_mass=20.0))
    b = nt.solve_statics(_pull(5.0), light, tip_force=[0.0, -20.0 * g, 0.0])
    np.testing.assert_allclose(a.tip_pose, b.tip_pose, atol=1e-12)
    # the weight bends the y–z beams of a tube bent in the x–z plane too (its frames turned)
    bent = nt.solve_statics(_pull(12.0), p)
    assert bent.converged and bent.tip_position[1] < 0
