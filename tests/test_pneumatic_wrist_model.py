"""Physics of the pneumatic wrist model (cj_envs.models.pneumatic_wrist)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cj_envs.models.pneumatic_wrist import (
    P_ATM,
    WristParams,
    WristSimulator,
    bending_vector,
    cylinder_force,
    drive_force,
    elastic_force,
    iso_flow_factor,
    joint_position,
    strain_energy,
    wire_displacements,
    wire_jacobian,
)

P = WristParams()
angles = st.floats(-math.pi, math.pi, allow_nan=False)
bends = st.floats(1e-3, P.theta_max, allow_nan=False)


def test_defaults_are_the_papers_values():
    assert (P.L, P.r, P.C, P.D, P.mu) == (20.0, 3.6, 0.1, 0.8, 0.9)
    assert P.EsIs == pytest.approx(4.2e-4 * 1e6)  # N·m² → N·mm²
    assert P.EwIw == pytest.approx(2.0e-4 * 1e6)
    assert P.A_u == pytest.approx(50.27, abs=0.01) and P.A_l == pytest.approx(43.2, abs=0.01)


@pytest.mark.parametrize(("field", "value"), [("EsIs", -1.0), ("mu", -0.1), ("L", 0.0), ("valve_tau", 0.0)])
def test_invalid_params_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        dataclasses.replace(P, **{field: value})


def test_inconsistent_geometry_rejected():
    with pytest.raises(ValueError, match="A_l"):
        WristParams(A_l=60.0)
    with pytest.raises(ValueError, match="stroke"):
        WristParams(stroke=3.0)


@given(angles, bends)
def test_eq2_eq3_round_trip(delta, theta):
    q = np.array([delta, theta])
    X = wire_displacements(q)
    np.testing.assert_allclose(X, [-P.r * theta * math.cos(delta), -P.r * theta * math.sin(delta),
                                   P.r * theta * math.cos(delta), P.r * theta * math.sin(delta)], atol=1e-12)
    q2 = joint_position(X)
    assert q2[1] == pytest.approx(theta, abs=1e-12)
    assert math.remainder(q2[0] - delta, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(wire_displacements(q2), X, atol=1e-12)


def test_atan2_form_differs_from_the_printed_form():
    # the printed tan^-1((X1-X3)/(X2-X4)) gives pi/2 - delta; the atan2 form inverts (2)
    q = np.array([0.3, 0.8])
    X = wire_displacements(q)
    printed = math.atan((X[0] - X[2]) / (X[1] - X[3]))
    assert printed == pytest.approx(math.pi / 2 - 0.3)
    assert joint_position(X)[0] == pytest.approx(0.3)


def test_delta_wraps_around():
    theta = 0.7
    for delta in (math.pi, -math.pi, 3 * math.pi, math.pi - 1e-9, -math.pi + 1e-9, 2 * math.pi + 0.4):
        X = wire_displacements(np.array([delta, theta]))
        d = joint_position(X)[0]
        assert -math.pi <= d <= math.pi
        assert math.remainder(d - delta, 2 * math.pi) == pytest.approx(0.0, abs=1e-8)
    # X is continuous across delta = ±pi
    a = wire_displacements(np.array([math.pi - 1e-6, theta]))
    b = wire_displacements(np.array([-math.pi + 1e-6, theta]))
    np.testing.assert_allclose(a, b, atol=1e-5)


def test_theta_zero_is_regular():
    q = np.array([1.2, 0.0])
    np.testing.assert_array_equal(wire_displacements(q), np.zeros(4))
    np.testing.assert_array_equal(joint_position(np.zeros(4)), [0.0, 0.0])
    assert strain_energy(q) == 0.0
    K = elastic_force(q)
    assert np.all(np.isfinite(K)) and np.allclose(K, 0.0)
    # the Jacobian of eq. (5) loses rank at theta = 0 (the delta column vanishes)
    assert np.linalg.matrix_rank(wire_jacobian(q)) == 1


def test_strain_energy_numbers_and_symmetry():
    theta = 0.9
    expected = 0.5 * theta**2 * (P.EsIs / P.L + P.EwIw * (1 / (P.L - P.r * theta) + 2 / P.L + 1 / (P.L + P.r * theta)))
    assert strain_energy(np.array([0.0, theta])) == pytest.approx(expected, rel=1e-12)
    for d in np.linspace(-3, 3, 7):
        e = strain_energy(np.array([d, theta]))
        assert strain_energy(np.array([d + math.pi / 2, theta])) == pytest.approx(e, rel=1e-12)  # 4 wires
        assert strain_energy(np.array([-d, theta])) == pytest.approx(e, rel=1e-12)
    # the wires stiffen the joint: more energy than the spring alone, growing faster than theta^2
    assert strain_energy(np.array([0.0, 2 * theta])) > 4 * strain_energy(np.array([0.0, theta]))


@settings(max_examples=60, deadline=None)
@given(angles, st.floats(0.05, P.theta_max))
def test_elastic_force_against_finite_difference(delta, theta):
    q = np.array([delta, theta])
    K = elastic_force(q)
    J = wire_jacobian(q)
    h = 1e-6
    dE = np.array([
        (strain_energy(q + [h, 0]) - strain_energy(q - [h, 0])) / (2 * h),
        (strain_energy(q + [0, h]) - strain_energy(q - [0, h])) / (2 * h),
    ])
    np.testing.assert_allclose(J.T @ K, dE, rtol=1e-6, atol=1e-6)
    # K is the minimum-norm distribution: it lies in the column space of J
    proj = J @ np.linalg.pinv(J)
    np.testing.assert_allclose(proj @ K, K, atol=1e-9)
    # and equals the paper's J (JᵀJ)⁻¹ ∂E/∂q where J has full rank
    np.testing.assert_allclose(K, J @ np.linalg.solve(J.T @ J, dE), rtol=1e-5, atol=1e-6)


def test_elastic_force_pulls_back_toward_straight():
    q = np.array([0.0, 1.0])  # bent toward +x: wire 3 is stretched (X3 > 0), wire 1 shortened
    K = elastic_force(q)
    assert K[2] > 0 > K[0]  # holding the bend needs a push on 3 and a pull on 1
    assert K[1] == pytest.approx(0.0, abs=1e-12) and K[3] == pytest.approx(0.0, abs=1e-12)


def test_drive_force_terms():
    q = np.array([0.4, 1.0])
    np.testing.assert_allclose(drive_force(q, np.zeros(4)), elastic_force(q))
    v = np.array([2.0, -1.0, 0.5, 0.0])
    F = drive_force(q, v)
    expected = P.C * v + P.D * np.sign(v) * math.exp(2 * P.mu * 1.0) + elastic_force(q)
    np.testing.assert_allclose(F, expected)


def test_cylinder_force_eq1():
    assert cylinder_force(0.5, 0.2) == pytest.approx(P.A_u * 0.5 - P.A_l * 0.2)
    assert P.max_force == pytest.approx(P.A_u * P.supply_pressure)


def test_batched_closed_forms_match_loops():
    rng = np.random.default_rng(0)
    q = np.stack([rng.uniform(-3, 3, (3, 5)), rng.uniform(0, 1.5, (3, 5))], axis=-1)
    X = wire_displacements(q)
    assert X.shape == (3, 5, 4)
    for i in range(3):
        for j in range(5):
            np.testing.assert_allclose(X[i, j], wire_displacements(q[i, j]))
            assert strain_energy(q)[i, j] == pytest.approx(float(strain_energy(q[i, j])))
            np.testing.assert_allclose(elastic_force(q)[i, j], elastic_force(q[i, j]))


def test_iso_flow_factor():
    b, lam = 0.3, 0.995
    assert iso_flow_factor(np.array(0.1), b, lam) == 1.0  # choked
    assert iso_flow_factor(np.array(1.0), b, lam) == 0.0
    pr = np.linspace(0, 1, 2001)
    psi = iso_flow_factor(pr, b, lam)
    assert np.all(np.diff(psi) <= 1e-12)  # monotone
    mid = 0.6
    assert iso_flow_factor(np.array(mid), b, lam) == pytest.approx(math.sqrt(1 - ((mid - b) / (1 - b)) ** 2))


# --- simulator -----------------------------------------------------------------------------

SIM = WristSimulator(P)


def _run(state, command, seconds, mode="valve", sim=SIM):
    return sim.advance(state, np.asarray(command, float), int(round(seconds / sim.dt)), mode=mode)


def test_rest_state_holds_its_pose():
    q0 = np.array([0.5, math.radians(60)])
    s = _run(SIM.rest_state(q0), np.zeros(4), 1.0)
    np.testing.assert_allclose(SIM.joint_position(s), q0, atol=1e-6)
    np.testing.assert_allclose(s.b_dot, 0.0, atol=1e-9)


def test_valves_bend_toward_the_pushed_wire():
    # spool +1 on cylinder 3 (push) and -1 on cylinder 1 (pull): X3 grows, the joint bends to delta = 0
    s = _run(SIM.rest_state(), [-1, 0, 1, 0], 0.3)
    delta, theta = SIM.joint_position(s)
    assert theta > math.radians(30)
    assert abs(delta) < 1e-6
    # open chambers reach supply and atmosphere
    gauge = SIM.gauge_pressures(s)
    assert gauge[2] == pytest.approx(P.supply_pressure, abs=1e-3)  # upper 3 fed
    assert gauge[4 + 2] == pytest.approx(0.0, abs=1e-3)  # lower 3 exhausted


def test_stiction_holds_small_force_offsets_and_slips_large_ones():
    q0 = np.array([0.0, math.radians(60)])
    friction = P.D * math.exp(2 * P.mu * q0[1])  # per wire, N
    K = elastic_force(q0)
    for offset, moves in ((0.6 * friction, False), (2.5 * friction, True)):
        ref = K + np.array([offset, 0.0, -offset, 0.0])  # push 1, pull 3: unbend
        s = _run(SIM.rest_state(q0), ref, 0.5, mode="force")
        dtheta = abs(SIM.joint_position(s)[1] - q0[1])
        assert (dtheta > math.radians(2)) == moves, (offset, dtheta)


def test_force_loop_tracks_a_reference():
    q0 = np.array([0.0, math.radians(45)])
    K = elastic_force(q0)
    s = _run(SIM.rest_state(q0), K, 0.3, mode="force")
    np.testing.assert_allclose(SIM.cylinder_forces(s), K, atol=0.2)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_finite_and_bounded_for_any_valve_input(seed):
    rng = np.random.default_rng(seed)
    s = SIM.rest_state(np.array([rng.uniform(-3, 3), rng.uniform(0, P.theta_max * 0.9)]))
    for _ in range(40):
        cmd = rng.choice([-1.0, 1.0], 4) if rng.random() < 0.5 else rng.uniform(-1, 1, 4)
        s = SIM.advance(s, cmd, 20)
        assert np.all(np.isfinite(s.b)) and np.all(np.isfinite(s.pressure)) and np.all(np.isfinite(s.b_dot))
        assert np.hypot(*s.b) <= P.theta_max + 1e-12
        assert np.all(s.pressure > 0)
        assert np.all(s.pressure < 2 * (P.supply_pressure + P_ATM))
        assert np.all(np.abs(SIM.wire_positions(s)) <= P.stroke + 1e-9)


def test_out_of_range_and_nan_commands_are_sanitised():
    s0 = SIM.rest_state()
    a = SIM.advance(s0, np.array([5.0, -7.0, np.nan, np.inf]), 20)
    b = SIM.advance(s0, np.array([1.0, -1.0, 0.0, 0.0]), 20)
    np.testing.assert_allclose(a.pressure, b.pressure)
    np.testing.assert_allclose(a.b, b.b)


def test_closed_chambers_follow_the_polytropic_law():
    # valves closed, the joint released from a bent pose with unbalanced pressures moves; each
    # sealed chamber keeps P·V^n constant
    q0 = np.array([0.0, 1.0])
    s = SIM.rest_state(q0)
    s = s.replace(pressure=np.full(8, 0.3 + P_ATM))
    X0 = SIM.wire_positions(s)

    def pvn(state, X):
        V = P.dead_volume + np.concatenate([P.A_u * (P.stroke + X), P.A_l * (P.stroke - X)])
        return state.pressure * V**P.polytropic_n

    inv0 = pvn(s, X0)
    s2 = SIM.advance(s, np.zeros(4), 200)
    assert abs(SIM.joint_position(s2)[1] - 1.0) > 0.05  # it did move
    np.testing.assert_allclose(pvn(s2, SIM.wire_positions(s2)), inv0, rtol=5e-3)


def test_batched_simulation_matches_single_runs():
    rng = np.random.default_rng(1)
    q = np.stack([rng.uniform(-3, 3, 3), rng.uniform(0.1, 1.2, 3)], axis=-1)
    cmds = rng.uniform(-1, 1, (10, 3, 4))
    batch = SIM.rest_state(q)
    singles = [SIM.rest_state(q[i]) for i in range(3)]
    for c in cmds:
        batch = SIM.advance(batch, c, 20)
        singles = [SIM.advance(singles[i], c[i], 20) for i in range(3)]
    for i in range(3):
        np.testing.assert_allclose(batch.b[i], singles[i].b, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(batch.pressure[i], singles[i].pressure, rtol=1e-12)


def test_rest_state_rejects_bends_past_the_stop():
    with pytest.raises(ValueError, match="theta_max"):
        SIM.rest_state(np.array([0.0, P.theta_max + 0.1]))


def test_bending_vector_is_signed_theta():
    np.testing.assert_allclose(bending_vector(np.array([0.0, -0.5])), bending_vector(np.array([math.pi, 0.5])),
                               atol=1e-12)


@pytest.mark.parametrize("mode", ["valve", "force"])
def test_advance_leaves_its_input_state_untouched(mode):
    # the internal steps update work arrays in place; the state given must not change
    s0 = SIM.rest_state(np.array([[0.2, 0.6], [1.0, 0.3]]))
    before = {k: v.copy() for k, v in dataclasses.asdict(s0).items()}
    s1 = SIM.advance(s0, np.array([[0.5, -0.5, 0.2, 0.0], [3.0, -2.0, 1.0, 0.0]]), 20, mode=mode)
    for k, v in dataclasses.asdict(s0).items():
        np.testing.assert_array_equal(v, before[k], err_msg=k)
    assert not np.allclose(s1.pressure, s0.pressure)
    s2 = SIM.advance(s0, np.array([[0.5, -0.5, 0.2, 0.0], [3.0, -2.0, 1.0, 0.0]]), 20, mode=mode)
    np.testing.assert_array_equal(s1.pressure, s2.pressure)  # deterministic, from the same start


def test_closed_forms_take_per_env_params():
    # stack_params gives fields of shape (n,): each element of the batch uses its own params
    from cj_envs.models._params import stack_params
    from cj_envs.models.pneumatic_wrist import equilibrium_pressures, strain_energy_gradient

    rng = np.random.default_rng(5)
    ps = [dataclasses.replace(P, r=rng.uniform(3.2, 3.8), L=rng.uniform(19, 21), EsIs=rng.uniform(300, 500),
                              EwIw=rng.uniform(150, 250), C=rng.uniform(0.05, 0.2), D=rng.uniform(0.5, 1.0),
                              mu=rng.uniform(0.5, 1.2), supply_pressure=rng.uniform(0.5, 0.7)) for _ in range(4)]
    sp = stack_params(ps)
    q = np.stack([rng.uniform(-3, 3, 4), rng.uniform(0.1, 1.2, 4)], axis=-1)
    v = rng.uniform(-5, 5, (4, 4))
    K = elastic_force(q, sp)
    pu, pl = equilibrium_pressures(K, sp)
    for i, p in enumerate(ps):
        np.testing.assert_allclose(wire_displacements(q, sp)[i], wire_displacements(q[i], p), rtol=1e-14)
        np.testing.assert_allclose(joint_position(wire_displacements(q, sp), sp)[i], q[i], rtol=1e-12)
        np.testing.assert_allclose(strain_energy(q, sp)[i], strain_energy(q[i], p), rtol=1e-14)
        np.testing.assert_allclose(strain_energy_gradient(bending_vector(q), sp)[i],
                                   strain_energy_gradient(bending_vector(q[i]), p), rtol=1e-13)
        np.testing.assert_allclose(K[i], elastic_force(q[i], p), rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(drive_force(q, v, sp)[i], drive_force(q[i], v[i], p), rtol=1e-13)
        np.testing.assert_allclose(wire_jacobian(q, sp)[i], wire_jacobian(q[i], p), rtol=1e-14)
        np.testing.assert_allclose(cylinder_force(pu, pl, sp)[i], cylinder_force(pu[i], pl[i], p), rtol=1e-14)
        np.testing.assert_allclose(cylinder_force(pu[i], pl[i], p), K[i], rtol=1e-9, atol=1e-9)
    assert np.ptp(K[:, 0]) > 0.1  # the params do differ
