"""Physics of the hybrid-arm statics model (cj_envs.models.hybrid_arm, MODELS.md §S)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cj_envs.models._params import scalar_fields
from cj_envs.models.hybrid_arm import (
    HybridArmParams,
    arc_transform,
    backbone_points,
    equilibrium_residual,
    forward_kinematics,
    potential_energy,
    solve_statics,
    transmitted_tension,
    wrist_kinematics,
)

DUAL = HybridArmParams()
SINGLE = HybridArmParams.single_segment()
PRE = DUAL.pretension

# The paper's traction cases (shaft labels → base tension, N); the other shafts carry 2 N.
DUAL_CASES = [
    {2: 6.96, 5: 15.22},
    {2: 7.56, 5: 15.07},
    {2: 9.96, 5: 17.0},
    {3: 8.37, 4: 15.97},
    {3: 8.55, 4: 14.88},
    {3: 7.82, 4: 10.11},
    {1: 2.22, 2: 8.17, 5: 14.24},
    {1: 5.21, 2: 8.04, 5: 12.71},
    {2: 8.53, 3: 3.18, 5: 13.22},
    {2: 7.62, 3: 3.9, 5: 12.2},
    {2: 3.11, 5: 10.55, 6: 3.56},
    {2: 2.46, 5: 8.63, 6: 4.57},
]
SINGLE_CASES = [
    {4: 2.71},
    {4: 5.3},
    {4: 7.54},
    {4: 10.42},
    {4: 12.4},
    {6: 2.75},
    {6: 13.61},
    {4: 3.39, 5: 3.51},
    {4: 12.28, 5: 5.9},
    {4: 11.0, 5: 8.65},
    {5: 5.96, 6: 12.2},
    {5: 8.79, 6: 10.33},
]


def tensions_for(case: dict[int, float], params: HybridArmParams, rest: float = PRE) -> np.ndarray:
    return np.array([case.get(label, rest) for label in params.shaft_labels])


def only(label: int, tension: float, params: HybridArmParams) -> np.ndarray:
    return tensions_for({label: tension}, params, rest=0.0)


def rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def numeric_jacobian(fun, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    cols = [(fun(x + h * e) - fun(x - h * e)) / (2 * h) for e in np.eye(x.size)]
    return np.array(cols).T


# ---------------------------------------------------------------------------------------------
# parameters
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("backbone_E", -60e3),
        ("shaft_E", 0.0),
        ("guide_tube_mu", -0.1),
        ("disk_mass", -1.0),
        ("disk_spacing", 0.0),
        ("pitch_limit", 4.0),
        ("shaft_end_segments", (2, 2, 3, 1, 1, 1)),
    ],
)
def test_invalid_params_raise_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        dataclasses.replace(DUAL, **{field: value})


def test_params_tuple_lengths_must_agree():
    with pytest.raises(ValueError, match="shaft_labels"):
        dataclasses.replace(DUAL, shaft_labels=(1, 2, 3))


def test_randomization_groups_name_scalar_fields():
    scalars = set(scalar_fields(DUAL))
    for group, names in HybridArmParams.RANDOMIZATION_GROUPS.items():
        # the shared names of MODELS.md, and "torsion" (ν of the backbone: GJ apart from E, Cosserat only)
        assert group in {"friction", "modulus", "lambda", "mass", "thermal", "torsion"}
        assert names and set(names) <= scalars, group
    # a group scales like randomization will: every field by one factor, and stays valid
    scaled = dataclasses.replace(
        DUAL, **{k: 1.3 * getattr(DUAL, k) for k in DUAL.RANDOMIZATION_GROUPS["modulus"]}
    )
    assert scaled.unit_EI == pytest.approx(1.3 * DUAL.unit_EI)


def test_stiffness_and_geometry_from_the_defaults():
    # EI_b = 60e3·π·1⁴/64, EI_s = 0.3·193e3·π·0.6⁴/64 (MODELS.md); shafts 1-3 pass all 10 units,
    # 4-6 only the proximal 5
    assert DUAL.backbone_EI == pytest.approx(2945.24, rel=1e-5)
    assert DUAL.shaft_EI == pytest.approx(368.344, rel=1e-5)
    assert np.allclose(DUAL.unit_EI[:5], DUAL.backbone_EI + 6 * DUAL.shaft_EI)
    assert np.allclose(DUAL.unit_EI[5:], DUAL.backbone_EI + 3 * DUAL.shaft_EI)
    assert DUAL.n_units == 10 and DUAL.backbone_length == 125.0
    assert DUAL.disk_spacing / DUAL.wiring_radius == pytest.approx(2.5)  # the paper's 0.4 ratio
    assert list(DUAL.shaft_end_disks) == [10, 10, 10, 5, 5, 5]
    assert SINGLE.n_units == 5 and SINGLE.shaft_labels == (4, 5, 6) and not SINGLE.has_wrist


def test_lumped_masses_keep_the_total_mass():
    # disks 1..n plus the whole backbone (half of each unit on each end disk; the fixed base
    # plate's share never moves, so the moving mass is n disks + backbone − half of unit 1)
    unit = DUAL.backbone_density * math.pi * DUAL.backbone_diameter**2 / 4 * DUAL.disk_spacing
    moving = DUAL.disk_point_masses[1:].sum()
    assert moving == pytest.approx(DUAL.n_units * DUAL.disk_mass + (DUAL.n_units - 0.5) * unit)


# ---------------------------------------------------------------------------------------------
# kinematics
# ---------------------------------------------------------------------------------------------


def test_arc_transform_is_the_constant_curvature_arc():
    rng = np.random.default_rng(1)
    length = 12.5
    for theta in [1e-4, 0.05, 0.2499, 0.2501, 0.7, 2.0]:
        beta = rng.uniform(-np.pi, np.pi)
        kappa = theta / length
        phi = theta * np.array([-math.sin(beta), math.cos(beta)])  # bend towards β
        T = arc_transform(phi, length)
        c, s = math.cos(theta), math.sin(theta)
        Ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
        R_ref = rot_z(beta) @ Ry @ rot_z(-beta)
        p_ref = np.array([(1 - c) / kappa * math.cos(beta), (1 - c) / kappa * math.sin(beta), s / kappa])
        assert np.allclose(T[:3, :3], R_ref, atol=1e-13)
        assert np.allclose(T[:3, 3], p_ref, atol=1e-12)


def test_unit_lengths_are_preserved():
    state = solve_statics(tensions_for(DUAL_CASES[7], DUAL), DUAL)
    pts = backbone_points(state.curvatures, DUAL, samples_per_unit=64)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1).reshape(DUAL.n_units, 64)
    assert np.allclose(seg.sum(axis=1), DUAL.disk_spacing, rtol=1e-5)  # polyline → arc length
    # the disk centres lie on the arcs: chord = 2 sin(θ/2)/κ
    kappa = state.curvature_magnitudes
    chords = np.linalg.norm(np.diff(state.disk_positions, axis=0), axis=1)
    assert np.allclose(chords, 2 * np.sin(kappa * DUAL.disk_spacing / 2) / kappa, rtol=1e-12)
    assert np.allclose(pts[::64], state.disk_positions, atol=1e-12)


def test_wrist_dh_chain():
    D = np.eye(4)
    straight = wrist_kinematics(D, DUAL)
    assert np.allclose(straight["tip_frame"], np.eye(4) + np.diag([0, 0, 0, 0]) + _tz(18.0))
    # pitch +90°: the jaw turns from +z to −y of the disk frame
    up = wrist_kinematics(D, DUAL, pitch=np.pi / 2)
    assert np.allclose(up["tip_frame"][:3, 3], [0, -18.0, 0], atol=1e-12)
    assert np.allclose(up["tip_frame"][:3, 2], [0, -1, 0], atol=1e-12)
    # roll about the approach axis moves no tip point but turns the jaws; opening is symmetric
    g = np.deg2rad(50)
    a = wrist_kinematics(D, DUAL, pitch=0.4, roll=0.0, grip=g)
    b = wrist_kinematics(D, DUAL, pitch=0.4, roll=1.1, grip=g)
    assert np.allclose(a["tip_frame"][:3, 3], b["tip_frame"][:3, 3], atol=1e-12)
    assert not np.allclose(a["jaw_points"], b["jaw_points"])
    jaws = b["jaw_points"]
    assert np.linalg.norm(jaws[0] - jaws[1]) == pytest.approx(2 * DUAL.jaw_length * math.sin(g / 2))
    assert np.allclose(jaws.mean(axis=0), b["tip_frame"][:3, 3])
    pivot = b["roll_frame"][:3, 3]
    assert np.allclose(np.linalg.norm(jaws - pivot, axis=1), DUAL.jaw_length)
    R = b["tip_frame"][:3, :3]
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.linalg.det(R) == pytest.approx(1.0)


def _tz(z: float) -> np.ndarray:
    T = np.zeros((4, 4))
    T[2, 3] = z
    return T


def test_wrist_rides_on_the_distal_disk():
    state = solve_statics(tensions_for(DUAL_CASES[0], DUAL), DUAL, wrist=(0.3, -0.8, 0.2))
    local = wrist_kinematics(np.eye(4), DUAL, 0.3, -0.8, 0.2)["tip_frame"]
    assert np.allclose(state.tip_frame, state.disk_frames[-1] @ local, atol=1e-12)
    single = solve_statics(tensions_for(SINGLE_CASES[2], SINGLE), SINGLE)
    assert np.allclose(single.tip_frame, single.disk_frames[-1], atol=1e-12)  # no wrist


# ---------------------------------------------------------------------------------------------
# statics
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("params", [DUAL, SINGLE], ids=["dual", "single"])
def test_straight_without_loads(params):
    state = solve_statics(np.zeros(params.n_shafts), params, gravity=False)
    assert state.converged and state.residual == 0.0
    assert np.allclose(state.curvatures, 0.0)
    assert np.allclose(state.tip_position, [0, 0, params.overall_length + params.wrist_length])
    assert np.allclose(state.disk_frames[:, :3, :3], np.eye(3))


def test_residual_is_the_gradient_of_the_potential_energy():
    rng = np.random.default_rng(7)
    u = rng.normal(scale=0.015, size=(DUAL.n_units, 2))
    kwargs = dict(tip_load=[0.3, -0.5, 0.2], gravity=True, wrist=(0.6, -0.4, 0.3))
    t = rng.uniform(0, 15, DUAL.n_shafts)
    r = equilibrium_residual(u, t, DUAL, **kwargs)
    ell = DUAL.disk_spacing

    def energy(phi_flat):
        return potential_energy(phi_flat.reshape(-1, 2) / ell, t, DUAL, **kwargs)

    h = 1e-5
    grad = np.array(
        [
            (energy((u * ell).ravel() + h * e) - energy((u * ell).ravel() - h * e)) / (2 * h)
            for e in np.eye(u.size)
        ]
    )
    assert np.allclose(grad, r.ravel(), rtol=1e-6, atol=1e-6 * np.abs(r).max())


def test_residual_is_batched():
    rng = np.random.default_rng(3)
    u = rng.normal(scale=0.01, size=(4, DUAL.n_units, 2))
    t = rng.uniform(0, 10, (4, DUAL.n_shafts))
    batch = equilibrium_residual(u, t, DUAL, tip_load=[0, -0.2, 0])
    for i in range(4):
        assert np.allclose(batch[i], equilibrium_residual(u[i], t[i], DUAL, tip_load=[0, -0.2, 0]))


@pytest.mark.parametrize("params", [DUAL, SINGLE], ids=["dual", "single"])
def test_a_single_shaft_bends_towards_its_own_angle(params):
    for s, label in enumerate(params.shaft_labels):
        state = solve_statics(only(label, 4.0, params), params, gravity=False)
        assert state.converged
        end = params.shaft_end_disks[s]
        sigma = np.deg2rad(params.shaft_angles[s])
        bent = state.bending_directions[:end]
        assert np.allclose(np.angle(np.exp(1j * (bent - sigma))), 0.0, atol=1e-9), label
        assert np.allclose(state.curvatures[end:], 0.0, atol=1e-12)  # beyond its termination: straight
        tip_dir = math.atan2(state.disk_positions[end, 1], state.disk_positions[end, 0])
        assert np.angle(np.exp(1j * (tip_dir - sigma))) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("params", [DUAL, SINGLE], ids=["dual", "single"])
def test_small_tension_gives_constant_curvature_t_r_over_ei(params):
    # the most distal shaft, at small tension, without gravity: κ = T r_w / EI_total in every unit
    tension = 0.5
    label = params.shaft_labels[0]
    state = solve_statics(only(label, tension, params), params, gravity=False, tol=1e-10)
    expected = tension * params.wiring_radius / params.unit_EI
    assert np.allclose(state.curvature_magnitudes, expected, rtol=0.02)
    for seg_end, seg_len in zip(params.segment_end_disks, params.disks_per_segment, strict=True):
        k = state.curvature_magnitudes[seg_end - seg_len : seg_end]
        assert np.ptp(k) < 1e-9 * k.mean()  # constant within a segment


def test_shaft_stiffness_adds_to_the_backbone():
    t = only(1, 0.5, DUAL)
    with_shafts = solve_statics(t, DUAL, gravity=False, tol=1e-10)
    bare = solve_statics(t, dataclasses.replace(DUAL, shaft_stiffness_factor=0.0), gravity=False, tol=1e-10)
    ratio = bare.curvature_magnitudes / with_shafts.curvature_magnitudes
    assert np.allclose(ratio, DUAL.unit_EI / DUAL.backbone_EI, rtol=1e-3)


def test_symmetric_opposed_tensions_cancel():
    # equal tensions on all shafts: straight (gravity off)
    state = solve_statics(np.full(6, 9.0), DUAL, gravity=False)
    assert np.allclose(state.curvatures, 0.0, atol=1e-12)
    # shafts 1 (0°) and 6 (180°) equal: the proximal segment stays straight, the distal bends to 0°
    state = solve_statics(tensions_for({1: 6.0, 6: 6.0}, DUAL, rest=0.0), DUAL, gravity=False)
    assert np.allclose(state.curvatures[:5], 0.0, atol=1e-12)
    assert np.all(state.curvature_magnitudes[5:] > 1e-3)
    assert np.allclose(state.bending_directions[5:], 0.0, atol=1e-9)


def test_rotating_the_tensions_rotates_the_shape():
    # shafts 1→2→3 (0°, 120°, 240°) and 4→6→5 (60°, 180°, 300°) are 120° apart: permuting the
    # tensions turns the arm by 120° about z
    t = np.array([7.0, 3.0, 2.0, 11.0, 2.0, 5.0])
    turned = t[[2, 0, 1, 4, 5, 3]]
    a = solve_statics(t, DUAL, gravity=False, tol=1e-10)
    b = solve_statics(turned, DUAL, gravity=False, tol=1e-10)
    assert np.allclose(b.disk_positions, a.disk_positions @ rot_z(2 * np.pi / 3).T, atol=1e-8)


def test_mirrored_tensions_mirror_the_shape():
    # y → −y maps 120° ↔ 240° (shafts 2, 3) and 60° ↔ 300° (4, 5); with gravity along −y the mirror
    # image under gravity along +y is the same as reflecting gravity, so compare without gravity
    t = np.array([4.0, 9.0, 2.0, 6.0, 3.0, 12.0])
    a = solve_statics(t, DUAL, gravity=False, tol=1e-10)
    b = solve_statics(t[[0, 2, 1, 4, 3, 5]], DUAL, gravity=False, tol=1e-10)
    assert np.allclose(b.disk_positions, a.disk_positions * [1, -1, 1], atol=1e-8)


def test_small_tip_load_matches_cantilever_theory():
    # single segment, no gravity, tiny tip force: PCC deflection F ℓ³ (n³/3 − n/12)/EI, which is
    # within 1 % of Euler-Bernoulli F L³ / (3 EI)
    force = 0.01
    state = solve_statics(np.zeros(3), SINGLE, gravity=False, tip_load=[0, -force, 0], tol=1e-12)
    n, ell, EI = SINGLE.n_units, SINGLE.disk_spacing, SINGLE.unit_EI[0]
    pcc = force * ell**3 * (n**3 / 3 - n / 12) / EI
    beam = force * SINGLE.backbone_length**3 / (3 * EI)
    droop = -state.tip_position[1]
    assert droop == pytest.approx(pcc, rel=2e-3)
    assert droop == pytest.approx(beam, rel=0.02)


def test_more_tip_load_droops_more():
    weights_g = [0, 1, 2, 5, 10, 20, 50, 200]  # the paper's hung weights
    for params in (SINGLE, DUAL):
        ys, guess = [], None
        for m in weights_g:
            load = [0.0, -m * 1e-3 * params.gravity_accel, 0.0]
            state = solve_statics(np.full(params.n_shafts, PRE), params, tip_load=load, guess=guess, tol=1e-10)
            assert state.converged
            assert np.allclose(state.disk_positions[:, 0], 0.0, atol=1e-9)  # stays in the y-z plane
            ys.append(state.tip_position[1])
            guess = state
        assert np.all(np.diff(ys) < 0), ys


def test_a_payload_is_a_tip_weight():
    t = np.full(6, PRE)
    mass = 20.0  # g
    held = solve_statics(t, dataclasses.replace(DUAL, payload_mass=mass), tol=1e-10)
    hung = solve_statics(t, DUAL, tip_load=[0, -mass * 1e-3 * DUAL.gravity_accel, 0], tol=1e-10)
    assert np.allclose(held.disk_positions, hung.disk_positions, atol=1e-9)
    assert held.tip_position[1] < solve_statics(t, DUAL).tip_position[1]
    weightless = solve_statics(t, dataclasses.replace(DUAL, payload_mass=mass), gravity=False)
    assert np.allclose(weightless.curvatures, 0.0)


def test_gravity_droops_in_the_vertical_plane():
    state = solve_statics(np.full(6, PRE), DUAL)
    y = state.disk_positions[:, 1]
    assert np.allclose(state.disk_positions[:, 0], 0.0, atol=1e-9)
    assert y[0] == 0.0 and np.all(np.diff(y) < 0)
    # heavier disks droop more; no gravity, no droop
    heavier = solve_statics(np.full(6, PRE), dataclasses.replace(DUAL, disk_mass=4.8))
    assert heavier.tip_position[1] < state.tip_position[1]
    assert solve_statics(np.full(6, PRE), DUAL, gravity=False).tip_position[1] == pytest.approx(
        0.0, abs=1e-12
    )


def test_the_wrist_weight_acts_at_its_centroid():
    t = np.full(6, PRE)
    straight = solve_statics(t, DUAL, wrist=(0.0, 0.0, 0.0))
    pitched = solve_statics(t, DUAL, wrist=(np.pi / 2, 0.0, 0.0))
    # pitched by 90°, the wrist's centroid no longer leads the distal disk: less droop there
    assert pitched.disk_positions[-1, 1] > straight.disk_positions[-1, 1]
    light = dataclasses.replace(DUAL, wrist_mass=0.0)
    a = solve_statics(t, light, wrist=(0.0, 0.0, 0.0))
    b = solve_statics(t, light, wrist=(np.pi / 2, 0.0, 0.0))
    assert np.allclose(a.disk_positions, b.disk_positions, atol=1e-12)


@pytest.mark.parametrize(
    ("params", "case"),
    [(DUAL, c) for c in DUAL_CASES] + [(SINGLE, c) for c in SINGLE_CASES],
    ids=[f"dual-{c}" for c in DUAL_CASES] + [f"single-{c}" for c in SINGLE_CASES],
)
def test_paper_traction_cases_converge_to_stable_plausible_shapes(params, case):
    t = tensions_for(case, params)
    state = solve_statics(t, params)
    assert state.converged and state.residual <= 1e-6
    assert np.all(np.isfinite(state.disk_frames))
    reach = np.linalg.norm(state.tip_position - state.disk_positions[0])
    assert (
        0.3 * (params.backbone_length + params.wrist_length)
        < reach
        <= params.backbone_length + params.wrist_length
    )
    assert np.all(state.curvature_magnitudes * params.disk_spacing < 0.5)  # < 29° per 12.5 mm unit
    # a stable equilibrium: the stiffness matrix (Hessian of the potential energy) is positive
    ell = params.disk_spacing
    H = numeric_jacobian(
        lambda x: equilibrium_residual(x.reshape(-1, 2) / ell, t, params).ravel(),
        (state.curvatures * ell).ravel(),
    )
    assert np.allclose(H, H.T, atol=1e-5 * np.abs(H).max())
    assert np.linalg.eigvalsh(0.5 * (H + H.T)).min() > 0


def test_paper_case_2_and_5_bends_between_the_two_shafts():
    t = tensions_for({2: 6.96, 5: 15.22}, DUAL)
    state = solve_statics(t, DUAL, gravity=False)
    deg = np.rad2deg(state.bending_directions)
    # distal: 1 and 3 at 2 N cancel 2 N of shaft 2 → exactly towards shaft 2 (120°)
    assert np.allclose(deg[5:], 120.0, atol=1e-6)
    # proximal: shaft 5 (300°) pulls harder than shaft 2 (120°) opposite it, 4 and 6 cancel
    assert np.allclose(deg[:5], -60.0, atol=1e-6)


def test_single_shaft_tension_sweep_bends_monotonically():
    angles = []
    for tension in [2.71, 5.3, 7.54, 10.42, 12.4]:  # the paper's shaft-4 sweep
        state = solve_statics(tensions_for({4: tension}, SINGLE), SINGLE, gravity=False)
        angles.append(state.curvature_magnitudes.sum() * SINGLE.disk_spacing)
        assert np.allclose(np.rad2deg(state.bending_directions), 60.0, atol=1e-6)
    assert np.all(np.diff(angles) > 0)


def test_insertion_translates_the_base():
    t = tensions_for(DUAL_CASES[4], DUAL)
    a = solve_statics(t, DUAL, wrist=(0.2, 0.1, 0.0))
    b = solve_statics(t, DUAL, wrist=(0.2, 0.1, 0.0), insertion=37.0)
    assert np.allclose(b.disk_positions, a.disk_positions + [0, 0, 37.0], atol=1e-9)
    assert np.allclose(b.tip_frame[:3, :3], a.tip_frame[:3, :3], atol=1e-12)


def test_warm_start_reuses_the_solution():
    t = tensions_for(DUAL_CASES[1], DUAL)
    cold = solve_statics(t, DUAL)
    again = solve_statics(t, DUAL, guess=cold)
    assert again.iterations == 0 and np.array_equal(again.curvatures, cold.curvatures)
    nudged = t * 1.02
    warm = solve_statics(nudged, DUAL, guess=cold, tol=1e-10)
    fresh = solve_statics(nudged, DUAL, tol=1e-10)
    assert warm.converged and fresh.converged
    assert np.allclose(warm.disk_positions, fresh.disk_positions, atol=1e-8)
    from_curvatures = solve_statics(nudged, DUAL, guess=cold.curvatures, tol=1e-10)
    assert np.allclose(from_curvatures.disk_positions, fresh.disk_positions, atol=1e-8)


def test_non_convergence_is_reported_not_hidden():
    t = tensions_for(DUAL_CASES[2], DUAL)
    state = solve_statics(t, DUAL, tol=1e-300, max_iter=3)
    assert not state.converged
    assert np.isfinite(state.residual) and state.residual > 0
    assert np.all(np.isfinite(state.disk_frames)) and np.all(np.isfinite(state.curvatures))
    good = solve_statics(t, DUAL)
    assert np.allclose(state.disk_positions, good.disk_positions, atol=1e-6)  # the best iterate


def test_solve_is_deterministic():
    t = tensions_for(DUAL_CASES[9], DUAL)
    a = solve_statics(t, DUAL, wrist=(0.1, 0.2, 0.3), tip_load=[0, -0.1, 0])
    b = solve_statics(t, DUAL, wrist=(0.1, 0.2, 0.3), tip_load=[0, -0.1, 0])
    assert np.array_equal(a.disk_frames, b.disk_frames) and a.residual == b.residual


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(tensions=[1, 2, 3]), "6 entries"),
        (dict(tensions=[-1, 2, 2, 2, 2, 2]), "only pull"),
        (dict(tensions=[np.nan, 2, 2, 2, 2, 2]), "not finite"),
        (dict(insertion=61.0), "insertion"),
        (dict(insertion=-1.0), "insertion"),
        (dict(wrist=(2.0, 0.0, 0.0)), "pitch"),
        (dict(wrist=(0.0, 0.0, -0.1)), "grip"),
        (dict(wrist=(0.0, 0.0)), "wrist"),
        (dict(tip_load=[0.0, 1.0]), "tip_load"),
        (dict(guess=np.zeros((3, 2))), "guess"),
        (dict(tol=0.0), "tol"),
    ],
)
def test_bad_input_raises_a_clear_error(kwargs, match):
    kwargs = {"tensions": np.full(6, PRE), **kwargs}
    with pytest.raises(ValueError, match=match):
        solve_statics(kwargs.pop("tensions"), DUAL, **kwargs)


def test_forward_kinematics_is_batched_and_checks_shapes():
    rng = np.random.default_rng(5)
    u = rng.normal(scale=0.01, size=(3, DUAL.n_units, 2))
    fk = forward_kinematics(u, DUAL, insertion=5.0, wrist=(0.2, 0.3, 0.1))
    assert fk["disk_frames"].shape == (3, DUAL.n_units + 1, 4, 4)
    one = forward_kinematics(u[1], DUAL, insertion=5.0, wrist=(0.2, 0.3, 0.1))
    assert np.allclose(fk["tip_frame"][1], one["tip_frame"])
    with pytest.raises(ValueError, match="curvatures"):
        forward_kinematics(np.zeros((4, 2)), DUAL)


def test_guide_tube_loss_is_a_capstan_whose_friction_grows_with_tension():
    assert transmitted_tension(10.0, dataclasses.replace(DUAL, guide_tube_mu=0.0)) == pytest.approx(10.0)
    motor = np.array([1e-3, 2.0, 10.0, 20.0, 50.0])
    base = transmitted_tension(motor, DUAL)
    capstan = math.exp(-DUAL.guide_tube_mu * DUAL.guide_tube_wrap)
    assert base[0] / motor[0] == pytest.approx(capstan, rel=1e-4)  # T << T_ref: the plain capstan
    assert np.all(np.diff(base / motor) < 0)  # the ratio falls as the tension grows
    assert np.all(np.diff(base) > 0) and np.all(base < motor)
    # integrating dT/dθ = −μ (1 + (T/T_ref)^p) T along the wrap gives the closed form
    from scipy.integrate import solve_ivp
    p = DUAL

    def rhs(_, T):
        return -p.guide_tube_mu * (1 + (T / p.guide_tube_tension_ref) ** p.guide_tube_growth_exponent) * T

    ode = solve_ivp(rhs, (0.0, p.guide_tube_wrap), [20.0], rtol=1e-10, atol=1e-12).y[0, -1]
    assert base[3] == pytest.approx(ode, rel=1e-7)
    more = transmitted_tension(10.0, dataclasses.replace(DUAL, guide_tube_mu=0.3))
    assert more < base[2] < 10.0
