"""Physics of the helical-joint model (cj_envs.models.helical_joint, MODELS.md §H)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cj_envs.models import helical_joint as hj
from cj_envs.models.helical_joint import (
    MATERIALS,
    HelicalJointParams,
    HelicalSeriesParams,
)

RNG = np.random.default_rng(20240505)  # test data only; the model itself draws nothing


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1.0]])


def _tz(d: float) -> np.ndarray:
    T = np.eye(4)
    T[2, 3] = d
    return T


# ------------------------------------------------------------------------------------------
# tables and section constants
# ------------------------------------------------------------------------------------------


def test_materials_are_table_2_and_3():
    names = ["316L", "18Ni300", "18Ni300-HT", "AlSi10Mg", "TC4", "In718", "In718-HT", "CoCrMo"]
    assert list(MATERIALS) == names
    m = MATERIALS["18Ni300-HT"]
    assert (m.E, m.G, m.yield_strength, m.yield_spread) == (170e3, 65.4e3, 1900.0, 100.0)
    assert (MATERIALS["AlSi10Mg"].lambda_theta, MATERIALS["AlSi10Mg"].lambda_y) == (1.282, 1.060)
    assert MATERIALS["CoCrMo"].E == 222e3 and MATERIALS["TC4"].G == 49.2e3
    # the paper's "ideal" factors are the table's means, to its three decimals
    lt = np.mean([m.lambda_theta for m in MATERIALS.values()])
    ly = np.mean([m.lambda_y for m in MATERIALS.values()])
    assert round(lt, 3) == hj.IDEAL_LAMBDA_THETA and round(ly, 3) == hj.IDEAL_LAMBDA_Y
    # every material's G/E is a plausible isotropic metal: nu = E/2G - 1 in (0.25, 0.35)
    for m in MATERIALS.values():
        assert 0.25 < m.E / (2 * m.G) - 1 < 0.35, m.name


def test_section_constants_of_the_fea_joint():
    p = HelicalJointParams()
    assert p.D == pytest.approx(3.1) and p.a == pytest.approx(1.9) and p.A == pytest.approx(1.52)
    assert p.I == pytest.approx(1.9 * 0.8**3 / 12)
    K = 1.9 * 0.512 / 8 * (16 / 3 - 3.36 * (0.8 / 1.9) * (1 - 0.8**4 / (12 * 1.9**4)))
    assert p.K == pytest.approx(K, rel=1e-12)
    assert p.K == pytest.approx(0.476952, rel=1e-5)


def test_default_params_are_tc4_and_from_material_overrides():
    assert HelicalJointParams() == HelicalJointParams.from_material("TC4")
    p = HelicalJointParams.from_material("In718", b=0.7, lambda_theta=1.3)
    assert (p.E, p.G, p.b, p.lambda_theta, p.material) == (186e3, 72.4e3, 0.7, 1.3, "In718")
    with pytest.raises(ValueError, match="unknown material"):
        HelicalJointParams.from_material("Steel")


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"E": -1.0}, "E"),
        ({"G": 0.0}, "G"),
        ({"lambda_theta": -1.28}, "lambda_theta"),
        ({"b": 1.5}, "b"),  # b >= pitch: the coils touch
        ({"D_I": 5.0}, "D_I"),
        ({"hole": 2.0}, "hole"),
        ({"N": 30.5}, "N"),
        ({"stress_concentration": 0.5}, "stress_concentration"),
        ({"l_0": math.nan}, "l_0"),
    ],
)
def test_invalid_params_raise_naming_the_field(changes, field):
    with pytest.raises(ValueError, match=field):
        dataclasses.replace(HelicalJointParams(), **changes)


def test_non_finite_forces_raise():
    with pytest.raises(ValueError, match="fx"):
        hj.bending_angle(np.array([1.0, np.nan]), 0.0)
    with pytest.raises(ValueError, match="fy"):
        hj.tip_pose(0.0, np.inf)
    with pytest.raises(ValueError, match="forces"):
        hj.series_configuration(np.zeros(3))


# ------------------------------------------------------------------------------------------
# statics: the paper's numbers, linearity, Castigliano
# ------------------------------------------------------------------------------------------


def test_bending_angle_of_the_fea_load_case():
    """18Ni300 at 38.7 N (Fig. 5): eq. (18) by hand, ≈ 71.5° (MODELS.md: ≈ 72°)."""
    p = HelicalJointParams.from_material("18Ni300")
    E, G, I, K, D = 160e3, 61.5e3, 1.9 * 0.512 / 12, p.K, 3.1
    expected = math.pi * 1.280 * 30 * 38.7 * D**2 / 4 * (1 / (E * I) + 1 / (G * K))
    theta = hj.bending_angle(38.7, 0.0, p)
    assert theta == pytest.approx(expected, rel=1e-12)
    assert math.degrees(theta) == pytest.approx(71.46, abs=0.01)
    y = hj.axial_compression(38.7, 0.0, p)
    A = 1.52
    assert y == pytest.approx(math.pi * 1.065 * 30 * 38.7 * D * (D**2 / (4 * G * K) + 1 / (A * G)), rel=1e-12)
    # the bent radius stays above the paper's "> 20 mm for every metallic joint"
    assert hj.bending_radius(38.7, 0.0, p) == pytest.approx((43.15 - y) / theta)
    assert hj.bending_radius(38.7, 0.0, p) > 20.0


def test_theta_and_y_are_linear_in_force():
    """The paper's FEA finding (Fig. 6): angle and compression proportional to tension."""
    p = HelicalJointParams.from_material("18Ni300")
    f = np.linspace(0.0, 38.7, 40)
    theta, y = hj.bending_angle(f, 0.0, p), hj.axial_compression(f, 0.0, p)
    assert np.allclose(np.diff(theta, 2), 0.0, atol=1e-12) and theta[0] == 0.0
    assert np.allclose(np.diff(y, 2), 0.0, atol=1e-12) and y[0] == 0.0
    # homogeneous of degree one in any direction, additive along a ray / within a quadrant for y
    fx, fy = RNG.uniform(-30, 30, (2, 50))
    k = RNG.uniform(0.1, 3.0, 50)
    assert np.allclose(hj.bending_angle(k * fx, k * fy, p), k * hj.bending_angle(fx, fy, p))
    assert np.allclose(hj.axial_compression(k * fx, k * fy, p), k * hj.axial_compression(fx, fy, p))
    gx, gy = np.copysign(RNG.uniform(0, 30, 50), fx), np.copysign(RNG.uniform(0, 30, 50), fy)
    assert np.allclose(
        hj.axial_compression(fx + gx, fy + gy, p),
        hj.axial_compression(fx, fy, p) + hj.axial_compression(gx, gy, p),
    )


def test_bending_depends_on_f_xy_compression_on_f_sum():
    """Eqs. (16)-(17): same F_xy → same θ in any plane; the axial load is largest at 45°."""
    phi = np.linspace(0, 2 * np.pi, 73)
    fx, fy = 20 * np.cos(phi), 20 * np.sin(phi)
    theta = hj.bending_angle(fx, fy)
    assert np.allclose(theta, theta[0])
    y = hj.axial_compression(fx, fy)
    assert y.max() == pytest.approx(math.sqrt(2) * y[0])
    assert np.allclose(hj.bending_plane(fx, fy)[1:-1], np.angle(np.exp(1j * phi[1:-1])))


def test_castigliano_energies_give_theta_and_y():
    """θ = ∂U/∂M = (2/D)∂U/∂F_xy (eqs. 4-8) and y = ∂U/∂F (eqs. 13-14), by central differences."""
    p = HelicalJointParams.from_material("AlSi10Mg")
    f, h = np.array([1.0, 7.5, 25.0]), 1e-4
    dU_b = (hj.bending_strain_energy(f + h, p) - hj.bending_strain_energy(f - h, p)) / (2 * h)
    assert np.allclose(2 / p.D * dU_b, hj.bending_angle(f, 0.0, p), rtol=1e-8)
    dU_a = (hj.axial_strain_energy(f + h, p) - hj.axial_strain_energy(f - h, p)) / (2 * h)
    assert np.allclose(dU_a, hj.axial_compression(f, 0.0, p), rtol=1e-8)
    # and the energy is the work of the moment, ½ M θ (left side of eq. 4)
    assert np.allclose(hj.bending_strain_energy(f, p), 0.5 * (p.D * f / 2) * hj.bending_angle(f, 0.0, p))


def test_cable_displacements_are_conjugate_to_tensions():
    """Castigliano's 2nd theorem: a tensioned cable's ΔL = ∂U/∂T (U = bending + axial energy)."""
    p = HelicalJointParams.from_material("TC4")

    def energy(fx, fy):
        return hj.bending_strain_energy(np.hypot(fx, fy), p) + hj.axial_strain_energy(abs(fx) + abs(fy), p)

    h = 1e-5
    for fx, fy in [(12.0, 5.0), (-8.0, 20.0), (-3.0, -17.0), (25.0, 0.0)]:
        dL = hj.cable_displacements(fx, fy, p)
        ix = 0 if fx > 0 else 2  # the active x cable
        iy = 1 if fy >= 0 else 3
        sx, sy = math.copysign(1, fx), math.copysign(1, fy)
        dUx = (energy(fx + sx * h, fy) - energy(fx - sx * h, fy)) / (2 * h)
        assert dL[ix] == pytest.approx(dUx, rel=1e-7)
        if fy != 0.0:
            dUy = (energy(fx, fy + sy * h) - energy(fx, fy - sy * h)) / (2 * h)
            assert dL[iy] == pytest.approx(dUy, rel=1e-7)


def test_displacement_kinematics_eqs_1_2():
    p = HelicalJointParams.from_material("18Ni300")
    fx, fy = RNG.uniform(-30, 30, (2, 20))
    dL = hj.cable_displacements(fx, fy, p)
    theta, beta, y = hj.bending_angle(fx, fy, p), hj.bending_plane(fx, fy), hj.axial_compression(fx, fy, p)
    # compression shortens opposite cables equally; bending lengthens one as it shortens the other
    assert np.allclose(dL[:, 0] + dL[:, 2], 2 * y) and np.allclose(dL[:, 1] + dL[:, 3], 2 * y)
    assert np.allclose(np.hypot(dL[:, 0] - dL[:, 2], dL[:, 1] - dL[:, 3]), p.D * theta)
    assert np.allclose(np.arctan2(dL[:, 1] - dL[:, 3], dL[:, 0] - dL[:, 2]), beta)
    # without compression (a shear-rigid joint: y ∝ 1/G) eqs. (1) and (2) hold exactly
    stiff = dataclasses.replace(p, G=1e15)
    dl = hj.cable_displacements(20.0, 0.0, stiff)[0]
    theta = hj.bending_angle(20.0, 0.0, stiff)
    assert hj.bending_angle_from_cable(dl, stiff) == pytest.approx(theta, rel=1e-9)
    assert hj.bending_radius_from_cable(dl, stiff) == pytest.approx(
        hj.bending_radius(20.0, 0.0, stiff), rel=1e-9
    )
    assert hj.bending_radius_from_cable(0.0, p) == np.inf
    with pytest.raises(ValueError, match="delta_L"):
        hj.bending_radius_from_cable(-1.0, p)


def test_forces_from_cable_pulls_inverts_the_model():
    p = HelicalJointParams.from_material("TC4")
    fx = RNG.uniform(-30, 30, 200)
    fy = RNG.uniform(-30, 30, 200)
    dL = hj.cable_displacements(fx, fy, p)
    pull_x = np.where(fx > 0, dL[:, 0], -dL[:, 2])
    pull_y = np.where(fy > 0, dL[:, 1], -dL[:, 3])
    gx, gy = hj.forces_from_cable_pulls(pull_x, pull_y, p)
    assert np.allclose(gx, fx, atol=1e-9) and np.allclose(gy, fy, atol=1e-9)


def test_forces_from_cable_pulls_leaves_short_cables_slack():
    """A pull smaller than the compression the other cable causes cannot be held: zero tension."""
    p = HelicalJointParams.from_material("TC4")
    pull_x, pull_y = 1.0, 0.05
    fx, fy = hj.forces_from_cable_pulls(pull_x, pull_y, p)
    assert fy == 0.0 and fx > 0.0
    dL = hj.cable_displacements(fx, fy, p)
    assert dL[0] == pytest.approx(pull_x)  # the taut cable is where it was commanded
    assert dL[1] > pull_y  # the slack one's path shortened more than it was pulled in
    zero = hj.forces_from_cable_pulls(np.zeros(3), np.zeros(3), p)
    assert np.all(zero[0] == 0) and np.all(zero[1] == 0)


def test_max_bending_angle_eq_3():
    p = HelicalJointParams()
    assert hj.max_bending_angle(p) == pytest.approx(2 * 30 * 1.4 / 5)
    assert hj.max_bending_angle(p, gap_only=True) == pytest.approx(2 * 30 * 0.6 / 5)


# ------------------------------------------------------------------------------------------
# kinematics
# ------------------------------------------------------------------------------------------


def test_tip_pose_matches_rz_ry_rz_and_the_arc():
    p = HelicalJointParams.from_material("AlSi10Mg")
    for fx, fy in [(10.0, 0.0), (-4.0, 7.0), (3.0, -9.5), (-10.0, -10.0)]:
        theta, beta = hj.bending_angle(fx, fy, p), hj.bending_plane(fx, fy)
        length = p.l_0 - hj.axial_compression(fx, fy, p)
        r = length / theta
        T = hj.tip_pose(fx, fy, p)
        R = _rz(beta) @ _ry(theta) @ _rz(-beta)
        assert np.allclose(T[:3, :3], R[:3, :3], atol=1e-12)
        expected = [r * (1 - math.cos(theta)) * math.cos(beta), r * (1 - math.cos(theta)) * math.sin(beta),
                    r * math.sin(theta)]
        assert np.allclose(T[:3, 3], expected, atol=1e-10)
        # the tip lies on the bending circle (centre (r cos β, r sin β, 0)) and is tangent to it
        centre = np.array([r * math.cos(beta), r * math.sin(beta), 0.0])
        assert np.linalg.norm(T[:3, 3] - centre) == pytest.approx(r)
        assert abs(np.dot(T[:3, 2], T[:3, 3] - centre)) < 1e-9


def test_arc_end_tangent_is_the_derivative_of_position():
    theta, beta, length, h = 1.1, 0.7, 40.0, 1e-5
    kappa = theta / length
    p_plus = hj.arc_transform(kappa * (length + h), beta, length + h)[:3, 3]
    p_minus = hj.arc_transform(kappa * (length - h), beta, length - h)[:3, 3]
    tangent = hj.arc_transform(theta, beta, length)[:3, 2]
    assert np.allclose((p_plus - p_minus) / (2 * h), tangent, atol=1e-8)


def test_straight_limit_is_exact_and_continuous():
    p = HelicalJointParams()
    T0 = hj.tip_pose(0.0, 0.0, p)
    assert np.array_equal(T0[:3, :3] == 0, ~np.eye(3, dtype=bool)) and np.allclose(T0[:3, :3], np.eye(3))
    assert T0[2, 3] == p.l_0 and np.all(np.isfinite(T0))
    for f in (1e-300, 1e-12, 1e-6):
        T = hj.tip_pose(f, -f, p)
        assert np.all(np.isfinite(T))
        assert np.allclose(T, T0, atol=1e-4 * f / 1e-6 + 1e-15)
    # first order: the tip moves sideways by l_0·θ/2 for small θ
    theta = hj.bending_angle(1e-3, 0.0, p)
    assert hj.tip_pose(1e-3, 0.0, p)[0, 3] == pytest.approx(p.l_0 * theta / 2, rel=1e-4)
    assert hj.bending_radius(0.0, 0.0, p) == np.inf


def test_rotation_is_orthonormal_over_the_workspace():
    f = np.linspace(-30, 30, 13)
    T = hj.tip_pose(f[:, None], f[None, :], HelicalJointParams.from_material("AlSi10Mg"))
    R = T[..., :3, :3]
    assert np.allclose(R @ np.swapaxes(R, -1, -2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0)
    assert np.all(T[..., 3, :] == [0, 0, 0, 1])


def test_quarter_turn_and_mirror_symmetry():
    """The four holes make the model symmetric under 90° turns and mirror images of the loads."""
    p = HelicalJointParams.from_material("In718")
    fx, fy = RNG.uniform(-30, 30, (2, 25))
    T = hj.tip_pose(fx, fy, p)
    turned = hj.tip_pose(-fy, fx, p)  # loads turned by +90° about z
    Rz = _rz(math.pi / 2)
    assert np.allclose(turned, Rz @ T @ Rz.T, atol=1e-10)
    M = np.diag([1.0, -1.0, 1.0, 1.0])  # mirror y → −y
    assert np.allclose(hj.tip_pose(fx, -fy, p), M @ T @ M, atol=1e-10)


def test_broadcasting_equals_scalar_calls():
    p = HelicalJointParams()
    fx, fy = np.array([[-5.0], [0.0], [12.0]]), np.array([-3.0, 0.0, 1.0, 20.0])
    T = hj.tip_pose(fx, fy, p)
    assert T.shape == (3, 4, 4, 4)
    for i in range(3):
        for j in range(4):
            assert np.array_equal(T[i, j], hj.tip_pose(fx[i, 0], fy[j], p))
    assert hj.cable_displacements(fx, fy, p).shape == (3, 4, 4)


# ------------------------------------------------------------------------------------------
# workspace (Fig. 8) and the elastic limit
# ------------------------------------------------------------------------------------------


def _lateral_reach(params: HelicalJointParams, f_max: float) -> float:
    f = np.linspace(-f_max, f_max, 21)
    T = hj.tip_pose(f[:, None], f[None, :], params)
    return float(np.max(np.hypot(T[..., 0, 3], T[..., 1, 3])))


def test_higher_modulus_gives_a_smaller_workspace():
    """Fig. 8: at the same cable forces, the stiffer the material the smaller the workspace."""
    by_modulus = sorted(MATERIALS.values(), key=lambda m: m.E)
    for f_max, materials in [(10.0, by_modulus), (30.0, [m for m in by_modulus if m.name != "AlSi10Mg"])]:
        reach = [_lateral_reach(HelicalJointParams.from_material(m.name), f_max) for m in materials]
        assert all(a > b for a, b in zip(reach, reach[1:], strict=False)), (f_max, reach)
        theta = [hj.bending_angle(f_max, f_max, HelicalJointParams.from_material(m.name)) for m in materials]
        assert all(a > b for a, b in zip(theta, theta[1:], strict=False))


def test_alsi10mg_yields_at_10_newton():
    """The paper: AlSi10Mg enters its plastic phase at 10 N (why Fig. 8 limits it to ±10 N)."""
    p = HelicalJointParams.from_material("AlSi10Mg")
    assert hj.yield_ratio(10.0, 0.0, p) == pytest.approx(1.0, abs=0.005)
    assert hj.is_elastic(9.9, 0.0, p) and not hj.is_elastic(10.1, 0.0, p)
    assert hj.max_elastic_force(p) == pytest.approx(10.0, rel=0.005)
    # the bending stress is the same for every material (statically determinate): only the yield differs
    assert hj.max_stress(10.0, 0.0, p) == pytest.approx(hj.max_stress(10.0, 0.0, HelicalJointParams()))


def test_fea_load_case_of_18ni300_is_its_yield_point():
    """Not used for calibration: 18Ni300's 1050 MPa falls within 1 % of the 38.7 N of Fig. 5."""
    p = HelicalJointParams.from_material("18Ni300")
    assert hj.max_elastic_force(p) == pytest.approx(38.7, rel=0.01)
    assert hj.yield_ratio(38.7, 0.0, p) == pytest.approx(1.0, abs=0.01)


def test_stress_is_the_nominal_bending_stress_times_the_concentration():
    p = HelicalJointParams()
    F = 20.0
    sigma_nom = (p.D * F / 2) * (p.b / 2) / p.I
    assert hj.nominal_bending_stress(F, 0.0, p) == pytest.approx(sigma_nom)
    plain = dataclasses.replace(p, stress_concentration=1.0)
    assert hj.max_stress(0.0, -F, plain) == pytest.approx(sigma_nom)
    assert hj.max_stress(12.0, 16.0, p) == pytest.approx(3.53 * sigma_nom)  # F_xy = 20 N


def test_316l_is_the_first_steel_to_yield():
    """The paper's 316L joint deformed plastically in its tests: the lowest elastic force of the steels."""
    limits = {name: hj.max_elastic_force(HelicalJointParams.from_material(name)) for name in MATERIALS}
    assert min(limits, key=limits.get) == "AlSi10Mg"
    steels = ["316L", "18Ni300", "18Ni300-HT"]
    assert min(steels, key=limits.get) == "316L"
    assert limits["316L"] < 30.0 < limits["18Ni300-HT"]


# ------------------------------------------------------------------------------------------
# two joints in series (Fig. 16)
# ------------------------------------------------------------------------------------------


def test_series_defaults_are_fig_16():
    s = HelicalSeriesParams()
    assert s.proximal.material == "18Ni300-HT" and s.distal.material == "TC4"
    cfg = hj.series_configuration(np.zeros(4), s)
    assert np.allclose(cfg.tip, _tz(s.proximal.l_0 + s.spacer_length + s.distal.l_0))
    assert np.all(cfg.theta == 0) and bool(cfg.is_elastic)


def test_series_with_idle_distal_cables_is_the_proximal_joint():
    s = dataclasses.replace(HelicalSeriesParams(), spacer_length=4.0)
    f1 = np.array([14.0, -6.0])
    cfg = hj.series_configuration(np.r_[f1, 0.0, 0.0], s)
    T1 = hj.tip_pose(*f1, s.proximal)
    assert np.allclose(cfg.proximal_tip, T1)
    assert np.allclose(cfg.tip, T1 @ _tz(4.0 + s.distal.l_0))


def test_distal_cables_load_the_proximal_joint():
    s = HelicalSeriesParams()
    f2 = np.array([10.0, 0.0])
    cfg = hj.series_configuration(np.r_[0.0, 0.0, f2], s)
    # the distal joint is as if alone
    assert cfg.theta[1] == pytest.approx(hj.bending_angle(*f2, s.distal))
    assert cfg.compression[1] == pytest.approx(hj.axial_compression(*f2, s.distal))
    # the proximal joint bends in the plane of the distal cable's hole, by its own compliance
    assert cfg.beta[0] == pytest.approx(s.cable_offset)
    assert cfg.theta[0] == pytest.approx(hj.bending_angle(*f2, s.proximal))
    # the paper's point: a stiffer proximal joint reduces the coupling
    same = dataclasses.replace(s, proximal=HelicalJointParams.from_material("TC4"))
    coupled = hj.series_configuration(np.r_[0.0, 0.0, f2], same)
    assert cfg.theta[0] < 0.8 * coupled.theta[0]
    assert coupled.theta[0] == pytest.approx(coupled.theta[1])
    # the proximal joint carries every tension axially
    cfg = hj.series_configuration(np.array([3.0, -4.0, 5.0, -6.0]), s)
    assert cfg.axial_force[0] == pytest.approx(18.0) and cfg.axial_force[1] == pytest.approx(11.0)


def test_series_pose_composes_the_two_arcs():
    s = dataclasses.replace(HelicalSeriesParams(), spacer_length=2.5)
    f = np.array([7.0, 12.0, -9.0, 4.0])
    cfg = hj.series_configuration(f, s)
    phi = s.cable_offset
    c, sn = math.cos(phi), math.sin(phi)
    b1 = f[:2] + np.array([c * f[2] - sn * f[3], sn * f[2] + c * f[3]])
    th1 = s.proximal.bending_compliance * np.linalg.norm(b1)
    l1 = s.proximal.l_0 - s.proximal.axial_compliance * np.abs(f).sum()
    T1 = _rz(math.atan2(b1[1], b1[0])) @ _ry(th1) @ _rz(-math.atan2(b1[1], b1[0]))
    T1[:3, 3] = hj.arc_transform(th1, math.atan2(b1[1], b1[0]), l1)[:3, 3]
    T2 = hj.tip_pose(f[2], f[3], s.distal)
    expected = T1 @ _tz(2.5) @ _rz(phi) @ T2 @ _rz(-phi)
    assert np.allclose(cfg.proximal_tip, T1) and np.allclose(cfg.tip, expected)


def test_series_cable_displacements_are_conjugate_to_tensions():
    """Castigliano over both joints checks the coupling geometry (hole offset, axial sum)."""
    s = HelicalSeriesParams()

    def energy(f):
        cfg = hj.series_configuration(f, s)
        return (
            hj.bending_strain_energy(cfg.bending_force[0], s.proximal)
            + hj.axial_strain_energy(cfg.axial_force[0], s.proximal)
            + hj.bending_strain_energy(cfg.bending_force[1], s.distal)
            + hj.axial_strain_energy(cfg.axial_force[1], s.distal)
        )

    f = np.array([6.0, -11.0, 8.0, 5.0])
    dL = hj.series_cable_displacements(f, s)
    active = [0, 3, 4, 5]  # +x, −y proximal; +x, +y distal
    h = 1e-5
    for k, idx in enumerate(active):
        e = np.zeros(4)
        e[k] = math.copysign(h, f[k])
        assert dL[idx] == pytest.approx((energy(f + e) - energy(f - e)) / (2 * h), rel=1e-6)
    # with the distal cables idle, the proximal cables are those of the proximal joint alone and
    # the distal ones follow the proximal arc only: their path lengths, measured as polylines
    # through the hole points of the bent joint, give the same shortening
    idle = np.array([6.0, -11.0, 0.0, 0.0])
    dL_idle = hj.series_cable_displacements(idle, s)
    assert np.allclose(dL_idle[:4], hj.cable_displacements(6.0, -11.0, s.proximal))
    theta1, beta1 = hj.bending_angle(6.0, -11.0, s.proximal), hj.bending_plane(6.0, -11.0)
    length1 = s.proximal.l_0 - hj.axial_compression(6.0, -11.0, s.proximal)
    u = np.linspace(0.0, 1.0, 4001)
    frames = hj.arc_transform(theta1 * u, beta1, length1 * u)
    for k, psi in enumerate(s.cable_offset + hj.CABLE_ANGLES):
        hole = np.array([0.5 * s.proximal.D * math.cos(psi), 0.5 * s.proximal.D * math.sin(psi), 0.0, 1.0])
        pts = (frames @ hole)[:, :3]
        path = np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1))
        assert dL_idle[4 + k] == pytest.approx(s.proximal.l_0 - path, abs=1e-5)
    batch = hj.series_cable_displacements(np.stack([f, -f, np.zeros(4)]), s)
    assert batch.shape == (3, 8) and np.allclose(batch[0], dL) and np.allclose(batch[2], 0.0)


# ------------------------------------------------------------------------------------------
# what domain randomization changes
# ------------------------------------------------------------------------------------------


def test_randomization_groups_and_choices_name_real_fields():
    for cls in (HelicalJointParams, HelicalSeriesParams):
        fields = {f.name for f in dataclasses.fields(cls)}
        for group, names in cls.RANDOMIZATION_GROUPS.items():
            assert group in {"friction", "modulus", "lambda", "mass", "thermal"}
            assert set(names) <= fields, (cls, group)
        for method in cls.RANDOMIZATION_CHOICES.values():
            assert callable(getattr(cls(), method))


def test_with_material_keeps_the_geometry():
    p = HelicalJointParams(b=0.7, N=28, stress_concentration=2.0)
    q = p.with_material("CoCrMo")
    assert (q.b, q.N, q.stress_concentration) == (0.7, 28, 2.0)
    assert (q.E, q.G, q.yield_strength, q.lambda_y, q.material) == (222e3, 84.6e3, 900.0, 1.065, "CoCrMo")
    with pytest.raises(ValueError, match="unknown material"):
        p.with_material("Ti")


def test_series_factors_scale_both_joints():
    s = HelicalSeriesParams()
    soft = dataclasses.replace(s, modulus_factor=0.5)
    f = np.array([5.0, 2.0, -3.0, 8.0])
    a, b = hj.series_configuration(f, s), hj.series_configuration(f, soft)
    assert np.allclose(b.theta, 2 * a.theta)  # θ ∝ 1/E and 1/G
    assert np.allclose(b.compression, 2 * a.compression)  # y ∝ 1/G
    assert np.allclose(b.max_stress, a.max_stress)  # statically determinate: stress unchanged
    lam = dataclasses.replace(s, lambda_theta_factor=1.1, lambda_y_factor=0.9)
    c = hj.series_configuration(f, lam)
    assert np.allclose(c.theta, 1.1 * a.theta) and np.allclose(c.compression, 0.9 * a.compression)
    assert s.with_distal_material("AlSi10Mg").distal.material == "AlSi10Mg"
    assert s.with_proximal_material("TC4").proximal.E == 129e3
    with pytest.raises(ValueError, match="modulus_factor"):
        dataclasses.replace(s, modulus_factor=-1.0)


# ------------------------------------------------------------------------------------------
# inversions: cable pulls → forces, tip target → forces
# ------------------------------------------------------------------------------------------


def test_series_forces_from_cable_pulls_round_trip():
    s = HelicalSeriesParams()
    f = RNG.uniform(-25, 25, (100, 4))
    dL = hj.series_cable_displacements(f, s)
    # the pulled cable of each pair: + side (index k) when f >= 0, − side (k + 2) otherwise
    pulls = np.empty_like(f)
    for j, (plus, minus) in enumerate([(0, 2), (1, 3), (4, 6), (5, 7)]):
        pulls[:, j] = np.where(f[:, j] >= 0, dL[:, plus], -dL[:, minus])
    # a taut cable can have a lengthening path (a proximal cable when the distal ones bend the
    # proximal joint away from it): that state has no positive pull, so it is left out here
    pulled_in = np.all(np.sign(pulls) == np.sign(f), axis=1)
    assert pulled_in.mean() > 0.5
    back, ok = hj.series_forces_from_cable_pulls(pulls[pulled_in], s)
    assert np.all(ok)
    assert np.allclose(back, f[pulled_in], atol=1e-8)


def test_series_forces_from_cable_pulls_is_complementary():
    """Taut cables sit at their pull; slack ones (zero tension) shortened at least by their pull."""
    s = HelicalSeriesParams()
    pulls = RNG.uniform(-2.0, 2.0, (200, 4))
    f, ok = hj.series_forces_from_cable_pulls(pulls, s)
    assert np.all(ok)
    assert np.all(f * np.where(np.signbit(pulls), -1, 1) >= 0)  # tension on the selected cable only
    dL = hj.series_cable_displacements(f, s)
    selected = np.stack([np.where(np.signbit(pulls[:, j]), dL[:, minus], dL[:, plus])
                         for j, (plus, minus) in enumerate([(0, 2), (1, 3), (4, 6), (5, 7)])], axis=1)
    taut = np.abs(f) > 1e-9
    assert np.allclose(selected[taut], np.abs(pulls)[taut], atol=1e-9)
    assert np.all(selected[~taut] >= np.abs(pulls)[~taut] - 1e-9)
    assert taut.any() and (~taut).any()  # both cases occur in the sample


def test_solve_tip_position_inverts_the_model():
    p = HelicalJointParams.from_material("In718")
    for fx, fy in RNG.uniform(-25, 25, (10, 2)):
        target = hj.tip_pose(fx, fy, p)[:3, 3]
        res = hj.solve_tip_position(target, p)
        assert res.converged and res.residual_mm < 1e-6
        assert np.allclose(res.forces, [fx, fy], atol=1e-5)
    # warm start from a neighbour converges in a few evaluations
    res2 = hj.solve_tip_position(hj.tip_pose(fx + 0.1, fy, p)[:3, 3], p, x0=res.forces)
    assert res2.converged and res2.n_evaluations <= 20
    # an unreachable target (off the 2-D workspace surface) is reported, not hidden
    far = hj.solve_tip_position(np.array([0.0, 0.0, 60.0]), p)
    assert not far.converged and far.residual_mm > 10.0 and np.all(np.isfinite(far.forces))


def test_direction_forces_is_exact():
    p = HelicalJointParams.from_material("18Ni300")
    f = RNG.uniform(-30, 30, (20, 2))
    axis = hj.tip_pose(f[:, 0], f[:, 1], p)[:, :3, 2]
    assert np.allclose(hj.direction_forces(axis, p), f, atol=1e-9)
    with pytest.raises(ValueError, match="axis"):
        hj.direction_forces(np.zeros(3), p)


def test_series_solve_tip_reaches_targets():
    s = HelicalSeriesParams()
    for f in RNG.uniform(-20, 20, (4, 4)):
        T = hj.series_tip_pose(f, s)
        res = hj.series_solve_tip(T[:3, 3], s)
        assert res.converged and res.residual_mm < 1e-3
        pose = hj.series_solve_tip(T[:3, 3], s, target_axis=T[:3, 2])
        assert pose.converged and pose.residual_deg < 0.1
        assert np.allclose(pose.forces, f, atol=1e-2)  # position + axis fix the four forces


def test_bounded_inversion_stays_in_the_drive_range():
    s = HelicalSeriesParams()
    f = np.array([-26.0, 5.0, -11.0, 24.0])  # a target needing near-limit tensions
    T = hj.series_tip_pose(f, s)
    free = hj.series_solve_tip(T[:3, 3], s)
    bounded = hj.series_solve_tip(T[:3, 3], s, max_force=27.0)
    assert bounded.converged and np.all(np.abs(bounded.forces) <= 27.0)
    assert free.converged  # the unbounded low-force solution may leave the range; both reach the tip
    one = hj.solve_tip_position(hj.tip_pose(25.0, -3.0)[:3, 3], max_force=26.0)
    assert one.converged and np.allclose(one.forces, [25.0, -3.0], atol=1e-5)
    with pytest.raises(ValueError, match="max_force"):
        hj.solve_tip_position(np.array([0.0, 0.0, 43.0]), max_force=-1.0)


def test_joint_configuration_is_the_separate_functions():
    p = HelicalJointParams.from_material("In718-HT")
    fx, fy = RNG.uniform(-30, 30, (2, 7))
    cfg = hj.joint_configuration(fx, fy, p)
    assert np.array_equal(cfg.theta, hj.bending_angle(fx, fy, p))
    assert np.array_equal(cfg.beta, hj.bending_plane(fx, fy))
    assert np.array_equal(cfg.compression, hj.axial_compression(fx, fy, p))
    assert np.allclose(cfg.tip, hj.tip_pose(fx, fy, p))
    assert np.allclose(cfg.cable_displacements, hj.cable_displacements(fx, fy, p))
    assert np.allclose(cfg.yield_ratio, hj.yield_ratio(fx, fy, p))
    assert np.allclose(cfg.max_stress, hj.max_stress(fx, fy, p))


# ------------------------------------------------------------------------------------------
# cable friction (capstan over the wrap) and the external tip load (issue 13, H)
# ------------------------------------------------------------------------------------------

G_ACC = 9.80665  # m/s², the paper's g in its stiffness g/k


def _frictional(p, mu: float):
    return dataclasses.replace(p, cable_mu=mu)


def test_frictionless_default_reproduces_the_paper_model_bit_for_bit():
    """μ = 0 is the paper's model: the friction path at μ = 0 gives the same bits as the
    frictionless one (the default path), for one joint and for the series."""
    assert HelicalJointParams().cable_mu == 0.0 and HelicalSeriesParams().cable_mu == 0.0
    f2 = RNG.uniform(-30, 30, (300, 2))
    f2[0] = 0.0
    c = hj.JointCoefficients.of(HelicalJointParams())
    plain, path = hj.joint_statics(f2, c, friction=False), hj.joint_statics(f2, c, friction=True)
    for a, b in zip(plain, path, strict=True):
        assert np.array_equal(a, b)
    f4 = RNG.uniform(-20, 20, (300, 4))
    cs = hj.SeriesCoefficients.of(HelicalSeriesParams())
    zero_mu = dataclasses.replace(cs, proximal=dataclasses.replace(cs.proximal, cable_mu=np.zeros(300)),
                                  distal=dataclasses.replace(cs.distal, cable_mu=np.zeros(300)))
    assert zero_mu.proximal.has_friction is False  # all zeros: still the plain path ...
    tiny = np.r_[1e-300, np.zeros(299)]
    forced = dataclasses.replace(zero_mu, proximal=dataclasses.replace(zero_mu.proximal, cable_mu=tiny))
    plain, path = hj.series_statics(f4, cs), hj.series_statics(f4, forced)  # ... one tiny μ takes the other
    for a, b in zip(plain, path, strict=True):
        assert np.array_equal(a[1:], b[1:])
    # and the pull inversions
    u = np.abs(RNG.uniform(0, 3, (50, 2)))
    assert np.array_equal(hj.forces_from_cable_pulls(u[:, 0], u[:, 1], c),
                          hj.forces_from_cable_pulls(u[:, 0], u[:, 1], _frictional(HelicalJointParams(), 0.0)))


def test_friction_closed_form_equals_the_integrated_capstan_rod():
    """θ = ln(1 + μθ₀)/μ and the tip of :meth:`_Arc.with_friction` against an independent ODE
    integration of the rod whose cable tensions fall as e^{−μφ} over the wrap φ."""
    from scipy.integrate import solve_ivp

    p = _frictional(HelicalJointParams(), 0.15)
    for fx, fy in ((18.0, -9.0), (0.5, 0.2), (-25.0, 24.0)):
        st = hj.joint_statics(np.array([[fx, fy]]), hj.JointCoefficients.of(p))
        c_t, c_y, mu = p.bending_compliance, p.axial_compliance, p.cable_mu
        f_xy, f_ax = math.hypot(fx, fy), abs(fx) + abs(fy)

        def rhs(s, u, f_xy=f_xy, f_ax=f_ax, c_t=c_t, c_y=c_y, mu=mu):
            d = math.exp(-mu * u[0])
            strain = 1.0 - c_y * f_ax * d / p.l_0
            return [c_t * f_xy / p.l_0 * d, strain * math.sin(u[0]), strain * math.cos(u[0]), c_y * f_ax * d / p.l_0]

        phi, lateral, axial, y = solve_ivp(rhs, [0, p.l_0], [0, 0, 0, 0], rtol=1e-12, atol=1e-12).y[:, -1]
        beta = math.atan2(fy, fx)
        assert st.theta[0] == pytest.approx(phi, rel=1e-9)
        assert st.compression[0] == pytest.approx(y, rel=1e-8)
        assert np.allclose(st.tip_position[0], [lateral * math.cos(beta), lateral * math.sin(beta), axial], atol=1e-8)
        assert np.allclose(hj.tip_pose(fx, fy, p)[:3, 3], st.tip_position[0], atol=1e-12)
        # the tip axis is the arc's at the reduced θ, and the bend stays in the plane β
        assert np.allclose(st.tip_axis[0], [math.sin(phi) * math.cos(beta), math.sin(phi) * math.sin(beta),
                                            math.cos(phi)], atol=1e-12)


def test_friction_bends_less_and_the_gap_grows_with_the_bend_fig_12():
    """Fig. 12: the model's error is small at small bends and grows at large ones, which the paper
    puts down to cable friction growing with the tension. The frictionless model (the paper's)
    against the frictional joint (standing in for the print) at the same measured tension: the
    tip gap grows monotonically, about quadratically (μθ₀²/2 in θ), and stays below 0.1 mm under 15°."""
    p0 = HelicalJointParams.from_material("18Ni300")
    p = _frictional(p0, 0.1)
    F = np.linspace(0.0, 30.0, 13)
    gap = np.linalg.norm(hj.tip_pose(F, 0 * F, p)[..., :3, 3] - hj.tip_pose(F, 0 * F, p0)[..., :3, 3], axis=-1)
    theta0 = hj.bending_angle(F, 0 * F, p0)
    assert np.all(np.diff(gap) > 0)
    assert np.all(gap[np.degrees(theta0) < 15] < 0.1)
    assert gap[-1] > 0.5  # at 55° the gap is 0.6 mm
    # the angle lost to friction: θ₀ − θ ≈ μθ₀²/2 for small μθ₀
    lost = theta0 - hj.bending_angle(F, 0 * F, p)
    assert np.allclose(lost[1:4], 0.5 * 0.1 * theta0[1:4] ** 2, rtol=0.1)
    ratio = gap[1:] / theta0[1:] ** 2
    assert ratio.max() / ratio.min() < 1.6  # about quadratic in the bend


def test_friction_keeps_the_pull_kinematics_and_costs_tension():
    """Friction scales θ, y and the cable shortenings by one ratio: a commanded pull gives the
    frictionless bend (eq. 1 holds as before) and needs larger tensions at the motor."""
    p0, p = HelicalJointParams(), _frictional(HelicalJointParams(), 0.2)
    fx0, fy0 = hj.forces_from_cable_pulls(2.0, -1.0, p0)
    fx, fy = hj.forces_from_cable_pulls(2.0, -1.0, p)
    assert abs(fx) > abs(fx0) and abs(fy) > abs(fy0) and np.sign(fx) == np.sign(fx0)
    assert hj.bending_angle(fx, fy, p) == pytest.approx(float(hj.bending_angle(fx0, fy0, p0)), rel=1e-12)
    d = hj.cable_displacements(fx, fy, p)
    assert d[0] == pytest.approx(2.0, rel=1e-12) and -d[3] == pytest.approx(-1.0, rel=1e-12)


def test_series_friction_round_trips_and_loses_tension_over_the_proximal_wrap():
    s = _frictional(HelicalSeriesParams(), 0.12)
    c = hj.SeriesCoefficients.of(s)
    f = np.array([[3.0, -7.5, 4.0, 2.0], [-10.0, 5.0, -6.0, 9.0], [0.0, 0.0, 12.0, -3.0]])
    st = hj.series_statics(f, c)
    back, ok = hj.series_forces_from_cable_pulls(st.pulled, c)
    assert ok.all() and np.allclose(back, f, atol=1e-9)
    cfg = hj.series_configuration(f, s)
    assert np.allclose(cfg.tip[:, :3, 3], st.tip_position, atol=1e-12)
    plain = hj.series_statics(f, hj.SeriesCoefficients.of(HelicalSeriesParams()))
    assert np.all(st.theta < plain.theta)
    # the distal joint sees its cables' tension after the proximal wrap: 1/(1 + μ θ₁₀)
    entry = 1.0 / (1.0 + 0.12 * plain.theta[:, 0])
    assert np.allclose(cfg.bending_force[:, 1], np.hypot(f[:, 2], f[:, 3]) * entry)
    # the loaded chain (an independent integration) agrees without load, to its 1/n² error
    chain = hj.loaded_statics(f, c, np.zeros((3, 6)), segments=24)
    assert np.allclose(chain.tip_position, st.tip_position, atol=2e-3)
    assert np.allclose(chain.pulled, st.pulled, atol=5e-5)


def test_loaded_chain_without_load_or_friction_is_the_arc():
    c = hj.JointCoefficients.of(HelicalJointParams())
    f = RNG.uniform(-30, 30, (5, 2))
    chain, arc = hj.loaded_statics(f, c, np.zeros((5, 6))), hj.joint_statics(f, c)
    assert chain.converged.all()
    for name in ("tip_position", "tip_axis", "pulled"):
        assert np.allclose(getattr(chain, name), getattr(arc, name), atol=1e-12)
    assert np.allclose(chain.theta[:, 0], arc.theta, atol=1e-12)
    assert np.allclose(chain.yield_ratio[:, 0], arc.yield_ratio, atol=1e-12)


def test_small_tip_force_is_the_cantilever_and_a_tip_moment_the_arc():
    p = HelicalJointParams()
    c = hj.JointCoefficients.of(p)
    EI = p.l_0 * p.D / (2.0 * p.bending_compliance)  # N·mm², eq. (18) with M = D F_xy/2
    W = 0.005
    chain = hj.loaded_statics(np.zeros((1, 2)), c, np.array([[W, 0, 0, 0, 0, 0]]))
    assert chain.tip_position[0, 0] == pytest.approx(W * p.l_0**3 / (3 * EI), rel=3e-3)  # F L³/(3 EI)
    assert chain.theta[0, 0] == pytest.approx(W * p.l_0**2 / (2 * EI), rel=3e-3)  # F L²/(2 EI)
    # a pure tip moment M about +y bends like a cable of tension 2M/D at +x (but compresses nothing)
    M = 20.0
    moment = hj.loaded_statics(np.zeros((1, 2)), c, np.array([[0, 0, 0, 0, M, 0]]))
    assert moment.theta[0, 0] == pytest.approx(p.bending_compliance * 2 * M / p.D, rel=1e-12)
    assert moment.compression[0, 0] == pytest.approx(0.0, abs=1e-12)
    # an axial pull stretches (negative compression) by the axial compliance of eq. (19)
    pull = hj.loaded_statics(np.zeros((1, 2)), c, np.array([[0, 0, 2.0, 0, 0, 0]]))
    assert pull.compression[0, 0] == pytest.approx(-2.0 * p.axial_compliance, rel=1e-12)


def _hung_weights(p, grams):
    """Fig. 13's test: no cable force, weights hung at the tip of the horizontal joint (gravity
    along −x of the base frame, whose z is the joint axis): tip drop (mm), tip angle (°), yield ratio."""
    w = np.asarray(grams, dtype=float) * 1e-3 * G_ACC
    load = np.zeros((len(w), 6))
    load[:, 0] = -w
    st = hj.loaded_statics(np.zeros((len(w), 2)), hj.JointCoefficients.of(p), load)
    assert st.converged.all()
    return -st.tip_position[:, 0], np.degrees(st.theta[:, 0]), st.yield_ratio[:, 0]


def test_stiffness_test_fig_14():
    """Fig. 14(b), (c) for the printed joints of Fig. 10: under the same weight the joints of
    stiffer metals deflect less, in displacement and angle; displacement is linear in the weight
    (the paper fits k by least squares, stiffness g/k); 316L (D_o = 6 mm, p = 1.3 mm, §III-A)
    leaves the elastic phase at large weights (its "phase 2")."""
    grams = np.array([5.0, 10.0, 20.0, 30.0, 40.0, 50.0])
    stiffness, angle = {}, {}
    for name in ("TC4", "18Ni300", "18Ni300-HT"):
        drop, ang, ratio = _hung_weights(HelicalJointParams.from_material(name), grams)
        k, c0 = np.polyfit(grams * 1e-3, drop, 1)  # mm/kg
        fit = np.polyval([k, c0], grams * 1e-3)
        assert np.max(np.abs(fit - drop)) < 0.02 * drop[-1]  # linear within 2 % over 5-50 g
        stiffness[name], angle[name] = G_ACC / k, ang[-1]  # N/mm
    by_modulus = sorted(stiffness, key=lambda n: MATERIALS[n].E)
    assert [stiffness[n] for n in by_modulus] == sorted(stiffness.values())
    assert [angle[n] for n in by_modulus] == sorted(angle.values(), reverse=True)
    assert stiffness["TC4"] == pytest.approx(0.0652, rel=0.02)  # 3 EI/L³ of eq. (18)'s EI = l_0 D/(2 dθ/dF_xy)
    # 316L, the paper's larger section: elastic at small weights, plastic ("phase 2") before 100 g,
    # while the heat-treated maraging steel stays elastic beyond 200 g
    p316 = HelicalJointParams.from_material("316L", D_o=6.0, pitch=1.3)
    _, _, ratio = _hung_weights(p316, [20.0, 50.0, 100.0])
    assert ratio[0] < 1.0 and ratio[-1] > 1.0
    _, _, ratio_ht = _hung_weights(HelicalJointParams.from_material("18Ni300-HT"), [200.0])
    assert ratio_ht[0] < 1.0


def test_loaded_statics_batches_and_series_loads():
    """Per-row results do not depend on the batch (rows stop iterating when they converge), and a
    weight on the series' tip bends both joints, the softer distal one more."""
    c = hj.JointCoefficients.of(HelicalJointParams())
    f = RNG.uniform(-20, 20, (4, 2))
    load = np.array([[0.3, 0, 0, 0, 0, 0], [0, -0.5, 0.2, 0, 0, 0], [0, 0, 0, 5.0, 0, 0], [0.1, 0.1, 0, 0, 0, 3.0]])
    batch = hj.loaded_statics(f, c, load)
    for i in range(4):
        one = hj.loaded_statics(f[i:i + 1], c, load[i:i + 1])
        for a, b in zip(batch, one, strict=True):
            assert np.array_equal(a[i], b[0])
    s = hj.SeriesCoefficients.of(HelicalSeriesParams())
    st = hj.loaded_statics(np.zeros((1, 4)), s, np.array([[-0.3, 0, 0, 0, 0, 0]]))
    assert st.converged.all() and st.tip_position[0, 0] < st.proximal_end[0, 0] < 0.0
    assert st.theta[0, 1] > 0.0 and st.theta[0, 0] > 0.0


def test_bending_radius_of_metallic_joints_exceeds_20_mm():
    """§III-D.1: "the bending radius of all metallic flexible joints is greater than 20 mm", over
    the workspace of Fig. 8 (F_x, F_y ∈ [−30, 30] N, AlSi10Mg [−10, 10] N)."""
    F = np.linspace(-30, 30, 25)
    fx, fy = np.meshgrid(F, F)
    for name in MATERIALS:
        scale = 1.0 / 3.0 if name == "AlSi10Mg" else 1.0
        r = hj.bending_radius(fx * scale, fy * scale, HelicalJointParams.from_material(name))
        assert r.min() > 20.0
