"""The hybrid arm against the numbers its paper states (papers/001, issue 13's S items).

One test (or a few) per stated quantity: the arm's lengths, the guide tube's motor-to-base
tension conversion, the in-plane shaft pairs, what the parallel-axis statement allows for shafts
that slide in their holes, and what the paper's load-test errors say about the backbone's size.
Each checks the paper's value, and where the old model disagreed, that the old choice fails.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cj_envs.models.hybrid_arm import HybridArmParams, solve_statics, transmitted_tension
from cj_envs.randomization import load_preset

DUAL = HybridArmParams()
SINGLE = HybridArmParams.single_segment()
KINEMATICS = ("pcc", "cosserat")


def _base_tensions(params: HybridArmParams, pulled: dict[int, float], rest: float = 2.0) -> np.ndarray:
    """Base tensions (N) in the order of ``params.shaft_labels``: the paper's shaft numbers in
    ``pulled``, the pretension on every other shaft."""
    return np.array([pulled.get(label, rest) for label in params.shaft_labels])


# --- length ---------------------------------------------------------------------------------------
def test_dual_arm_is_140_75_mm_long_with_11_marker_disks():
    # § dual-segment experiments: "11 reflective markers located at the spacer disks", "the overall
    # length of the dual-segment flexible continuum robot is 140.75 mm", 12.5 mm between disks
    assert DUAL.n_units + 1 == 11 and DUAL.disk_spacing == 12.5
    assert DUAL.overall_length == pytest.approx(140.75, abs=1e-12)
    for kinematics in KINEMATICS:
        straight = solve_statics(np.zeros(6), DUAL, gravity=False, kinematics=kinematics)
        assert straight.disk_positions[-1, 2] == pytest.approx(140.75, abs=1e-9)  # carriage at z = 0


def test_single_segment_length_from_the_papers_error_ratios():
    # "the maximum Euclidean distance ... is 0.9 mm, accounting for 1.33 % of the length", "the
    # average ... is 0.6 mm, equivalent to 0.89 %": the length that rounds both ratios right
    def ratios(length):
        return round(100 * 0.9 / length, 2), round(100 * 0.6 / length, 2)

    assert SINGLE.n_units == 5 and SINGLE.overall_length == pytest.approx(67.5)
    assert ratios(SINGLE.overall_length) == (1.33, 0.89)
    assert ratios(SINGLE.backbone_length) == (1.44, 0.96)  # the old model's 62.5 mm does not


@pytest.mark.parametrize("kinematics", KINEMATICS)
def test_the_base_stretch_is_rigid_it_moves_the_arm_but_changes_no_shape(kinematics):
    t = _base_tensions(DUAL, {2: 6.96, 5: 15.22})
    at = solve_statics(t, DUAL, insertion=10.0, wrist=(0.3, 0.0, 0.0), kinematics=kinematics)
    flush = solve_statics(t, dataclasses.replace(DUAL, base_length=0.0), insertion=10.0, wrist=(0.3, 0.0, 0.0),
                          kinematics=kinematics)
    assert at.converged and flush.converged
    assert np.allclose(at.disk_positions - [0, 0, DUAL.base_length], flush.disk_positions, atol=1e-8)
    assert np.allclose(at.tip_position - [0, 0, DUAL.base_length], flush.tip_position, atol=1e-8)


# --- the guide tube (motor to base) --------------------------------------------------------------
def test_guide_tube_turns_the_papers_motor_tensions_into_its_base_tensions():
    # § dual-segment experiments: "under the configuration of 2 and 5 (6.96, 15.22 N), the traction
    # on the corresponding motor output end is 2 and 5 (10, 50 N)"
    base = transmitted_tension(np.array([10.0, 50.0]), DUAL)
    assert base == pytest.approx([6.96, 15.22], abs=0.005)
    # a constant capstan factor gives one of them at most: the old exp(-0.1 π/2) gave 8.55, 42.73 N
    old = 10.0 * np.exp(-0.1 * np.pi / 2), 50.0 * np.exp(-0.1 * np.pi / 2)
    assert old == pytest.approx((8.55, 42.73), abs=0.005)
    assert 6.96 / 10.0 != pytest.approx(15.22 / 50.0, rel=0.5)


def test_guide_tube_reaches_the_papers_largest_base_traction():
    # the tests pull up to 17 N at the base ("2 and 5 (9.96, 17 N)"): the tube's saturation lies above
    assert transmitted_tension(200.0, DUAL) > 17.0
    p2 = dataclasses.replace(DUAL, guide_tube_growth_exponent=2.0)  # the p = 2 fit would not reach it
    p2 = dataclasses.replace(p2, guide_tube_mu=0.16903, guide_tube_tension_ref=13.881)
    assert transmitted_tension(np.array([10.0, 50.0]), p2) == pytest.approx([6.96, 15.22], abs=0.005)
    assert transmitted_tension(1e6, p2) < 17.0


def test_guide_tube_friction_stays_randomizable():
    rough = dataclasses.replace(DUAL, guide_tube_mu=2 * DUAL.guide_tube_mu)
    assert np.all(transmitted_tension(np.array([10.0, 50.0]), rough) < [6.9, 15.1])
    assert transmitted_tension(23.0, dataclasses.replace(DUAL, guide_tube_mu=0.0)) == pytest.approx(23.0)
    assert "guide_tube_mu" in HybridArmParams.RANDOMIZATION_GROUPS["friction"]
    for preset in ("moderate", "wide"):
        spec = load_preset("cj_envs/HybridArmReach-v0", preset)
        assert {"friction", "guide_tube_tension_ref"} <= set(spec)


# --- shaft layout: the in-plane pairs ---------------------------------------------------------------
IN_PLANE = [  # § dual-segment experiments: the six in-plane traction configurations (base, N)
    {2: 6.96, 5: 15.22}, {2: 7.56, 5: 15.07}, {2: 9.96, 5: 17.0},
    {3: 8.37, 4: 15.97}, {3: 8.55, 4: 14.88}, {3: 7.82, 4: 10.11},
]


def _out_of_plane_mm(params: HybridArmParams, pulled: dict[int, float], kinematics: str = "pcc") -> float:
    """Largest distance (mm) of a disk from the plane through the arm's axis and the first pulled
    shaft's hole, gravity off."""
    state = solve_statics(_base_tensions(params, pulled), params, gravity=False, kinematics=kinematics)
    assert state.converged
    label = min(pulled)
    angle = np.deg2rad(params.shaft_angles[params.shaft_labels.index(label)])
    normal = np.array([-np.sin(angle), np.cos(angle), 0.0])
    return float(np.abs((state.disk_positions - state.disk_positions[0]) @ normal).max())


def test_in_plane_pairs_lie_opposite_each_other():
    angle = dict(zip(DUAL.shaft_labels, DUAL.shaft_angles, strict=True))
    assert (angle[5] - angle[2]) % 360 == 180 and (angle[4] - angle[3]) % 360 == 180


@pytest.mark.parametrize("pulled", IN_PLANE, ids=[",".join(map(str, c)) for c in IN_PLANE])
def test_papers_in_plane_tests_bend_the_arm_in_one_plane(pulled):
    assert _out_of_plane_mm(DUAL, pulled) < 1e-9
    bent = solve_statics(_base_tensions(DUAL, pulled), DUAL, gravity=False)
    assert np.linalg.norm(bent.disk_positions[:, :2], axis=-1).max() > 5.0  # and it does bend (an S)


def test_in_plane_pairs_with_cosserat_kinematics():
    assert _out_of_plane_mm(DUAL, IN_PLANE[0], "cosserat") < 1e-7


def test_the_old_layout_puts_shafts_2_and_5_out_of_plane():
    old = dataclasses.replace(DUAL, shaft_angles=(0.0, 120.0, 240.0, 60.0, 180.0, 300.0))
    state = solve_statics(_base_tensions(old, IN_PLANE[0]), old, gravity=False)
    xy = state.disk_positions[:, :2] - state.disk_positions[0, :2]
    normal = np.linalg.svd(xy, full_matrices=False)[2][1]  # of the best plane through the axis
    assert np.abs(xy @ normal).max() == pytest.approx(3.1, abs=0.1)  # the 3.1 mm


# --- shaft stiffness: the parallel-axis statement ------------------------------------------------------
def test_sliding_shafts_add_their_own_bending_stiffness_only():
    own = 0.3 * 193e3 * np.pi * 0.6**4 / 64  # N·mm²: 368 per wound shaft
    assert DUAL.shaft_steiner_fraction == 0.0
    assert DUAL.unit_EI[:5] == pytest.approx(DUAL.backbone_EI + 6 * own)
    assert DUAL.unit_EI[5:] == pytest.approx(DUAL.backbone_EI + 3 * own)
    # the parallel-axis term E A r²/2 per shaft: 4.09e6 N·mm² for the six, 1390x the backbone's EI
    steiner = 6 * 193e3 * np.pi * 0.6**2 / 4 * 5.0**2 / 2
    bonded = dataclasses.replace(DUAL, shaft_steiner_fraction=1.0)
    assert bonded.unit_EI[0] - DUAL.unit_EI[0] == pytest.approx(steiner)
    assert steiner / DUAL.backbone_EI > 1000


def test_full_parallel_axis_term_would_make_the_arm_unbendable():
    t = _base_tensions(DUAL, IN_PLANE[0])
    free = solve_statics(t, DUAL, gravity=False)
    bonded = solve_statics(t, dataclasses.replace(DUAL, shaft_steiner_fraction=1.0), gravity=False)

    def tilt_deg(s):  # the largest tilt of a disk from the base axis
        return float(np.degrees(np.arccos(np.clip(s.disk_frames[:, 2, 2], -1.0, 1.0))).max())

    assert tilt_deg(free) > 20.0  # the paper's arm bends visibly (its Figures 17, 18)
    assert tilt_deg(bonded) < 0.1
    assert np.linalg.norm(bonded.disk_positions[:, :2], axis=-1).max() < 0.1  # mm


def test_shaft_stiffness_params_are_randomized_by_the_presets():
    for preset in ("moderate", "wide"):
        assert "shaft_stiffness_factor" in load_preset("cj_envs/HybridArmReach-v0", preset)
    assert "shaft_steiner_fraction" in load_preset("cj_envs/HybridArmReach-v0", "wide")


# --- rest shape: the backbone's size ----------------------------------------------------------------
def _load_deflection_mm(params: HybridArmParams, grams: float) -> float:
    """Drop of the distal disk (mm) when ``grams`` hang at the tip, gravity on, shafts slack."""
    bare = solve_statics(np.zeros(params.n_shafts), params)
    loaded = solve_statics(np.zeros(params.n_shafts), dataclasses.replace(params, payload_mass=grams))
    assert bare.converged and loaded.converged
    return float(bare.disk_positions[-1, 1] - loaded.disk_positions[-1, 1])


def test_load_test_errors_bound_the_backbone_size():
    # § load tests: "the maximum error ratio increases to 6.81 % when the external load is 200 g"
    # (single segment), 3.41 % for the dual arm. A model error of 4.6 mm needs a deflection at
    # least about as large: the default Ø1.0 mm backbone gives it, a Ø2.0 mm one (3.4 mm) would not.
    assert _load_deflection_mm(SINGLE, 200.0) > 0.0681 * SINGLE.overall_length
    assert _load_deflection_mm(DUAL, 200.0) > 0.0341 * DUAL.overall_length
    stiff = dataclasses.replace(SINGLE, backbone_diameter=2.0)
    assert _load_deflection_mm(stiff, 200.0) < 0.0681 * SINGLE.overall_length


def test_rest_droop_scales_with_the_backbone_diameter():
    def droop(d):
        s = solve_statics(np.full(6, DUAL.pretension), dataclasses.replace(DUAL, backbone_diameter=d))
        return float(s.disk_positions[0, 1] - s.disk_positions[-1, 1])

    nominal = droop(1.0)
    assert nominal == pytest.approx(17.6, abs=0.1)  # mm, 14 % of the backbone: the number documented in the model
    assert droop(1.25) < 0.6 * nominal  # EI_b goes as d^4: 2.4x at 1.25 mm


def test_backbone_diameter_is_randomized_by_the_presets():
    for preset in ("moderate", "wide"):
        spec = load_preset("cj_envs/HybridArmReach-v0", preset)
        assert spec["backbone_diameter"]["relative"] is True
        assert spec["backbone_diameter"]["low"] < 1.0 < spec["backbone_diameter"]["high"]
