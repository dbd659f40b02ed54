"""Cosserat (Kirchhoff rod) statics of the hybrid arm (issue 17): textbook rod cases, the
rigid-torsion limit against the PCC solver, the energy principle, symmetry, batching, failures."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cj_envs.models._params import param, stack_params
from cj_envs.models.hybrid_arm import HybridArmParams, potential_energy, solve_statics
from cj_envs.models.hybrid_arm_cosserat import (
    CosseratArmState,
    cosserat_potential_energy,
    cosserat_residual,
    solve_statics_cosserat,
    torsional_stiffness,
)

FINE = 1e-11  # N·mm: solver tolerance for the textbook comparisons


@dataclasses.dataclass(frozen=True)
class _TorsionParams(HybridArmParams):
    """HybridArmParams with the torsion fields, for as long as the model's params lack them."""

    backbone_poisson: float = param(0.33, "-", "NiTi Poisson ratio", low=0.0, high=0.5)
    backbone_GJ: float | None = None


def _params(base: str = "dual", **overrides) -> HybridArmParams:
    has = {f.name for f in dataclasses.fields(HybridArmParams)} >= {"backbone_poisson", "backbone_GJ"}
    cls = HybridArmParams if has else _TorsionParams
    return cls.single_segment(**overrides) if base == "single" else cls(**overrides)


def _rigid(params: HybridArmParams) -> HybridArmParams:
    return dataclasses.replace(params, backbone_GJ=1e6 * torsional_stiffness(params))


def test_torsional_stiffness_of_the_backbone_alone():
    p = _params()
    G = p.backbone_E / (2.0 * (1.0 + 0.33))
    assert torsional_stiffness(p) == pytest.approx(G * math.pi * p.backbone_diameter**4 / 32.0, rel=1e-12)
    assert torsional_stiffness(dataclasses.replace(p, backbone_poisson=0.5)) < torsional_stiffness(p)
    assert torsional_stiffness(dataclasses.replace(p, backbone_GJ=1234.0)) == 1234.0
    # the shafts add bending stiffness (EI) but no torsional stiffness: GJ is below every unit's EI
    assert torsional_stiffness(p) < p.unit_EI.min()


@pytest.mark.parametrize("angle", [0.0, 0.7, 2.0])
def test_cantilever_tip_force_gives_FL3_over_3EI(angle):
    p = _params("single")
    EI, L = float(p.unit_EI[0]), p.backbone_length
    F = 1e-3  # N: the tip moves by ~0.02 mm, so the geometric nonlinearity is ~1e-8 relative
    direction = np.array([math.cos(angle), math.sin(angle), 0.0])
    s = solve_statics_cosserat(np.zeros(3), p, tip_load=F * direction, gravity=False, tol=FINE)
    assert s.converged
    deflection = F * L**3 / (3.0 * EI)
    assert s.tip_position[:2] == pytest.approx(deflection * direction[:2], rel=1e-5, abs=1e-12)
    # the tip rotates by F L² / 2EI about the axis normal to the force
    slope = np.linalg.norm(s.tip_frame[:2, 2])
    assert slope == pytest.approx(F * L**2 / (2.0 * EI), rel=1e-5)
    assert abs(s.total_twist) < 1e-12


def test_cantilever_of_the_dual_arm_with_its_wrist_integrates_the_unit_stiffnesses():
    """δ = F ∫ (L + w − s)² / EI(s) ds: the proximal units carry six shafts, the distal three,
    and the rigid wrist (w = 18 mm) lengthens the lever."""
    p = _params()
    ell, w, L = p.disk_spacing, p.wrist_length, p.backbone_length
    a = np.arange(p.n_units) * ell
    lever = L + w
    expected = np.sum(((lever - a) ** 3 - (lever - a - ell) ** 3) / 3.0 / p.unit_EI)
    F = 1e-3
    s = solve_statics_cosserat(np.zeros(6), p, tip_load=[0.0, F, 0.0], gravity=False, tol=FINE)
    assert s.tip_position[1] == pytest.approx(F * expected, rel=1e-5)
    # the PCC model approximates the same beam by constant curvature per unit: close, not exact
    pcc = solve_statics(np.zeros(6), p, tip_load=[0.0, F, 0.0], gravity=False, tol=1e-12)
    assert pcc.tip_position[1] == pytest.approx(F * expected, rel=2e-2)


@pytest.mark.parametrize("axis_angle", [0.0, 1.0])
def test_pure_moment_bends_into_an_arc_of_curvature_M_over_EI(axis_angle):
    p = _params("single")
    EI, L = float(p.unit_EI[0]), p.backbone_length
    kappa = 1.0 / L  # a 1 rad bend: far from small deflection
    axis = np.array([math.cos(axis_angle), math.sin(axis_angle), 0.0])
    couple = np.concatenate([np.zeros(3), kappa * EI * axis])
    for steps in (1, 3):  # a constant-curvature unit is integrated exactly by any number of steps
        s = solve_statics_cosserat(np.zeros(3), p, tip_load=couple, gravity=False, tol=FINE, steps_per_unit=steps)
        assert s.converged
        arc = np.arange(p.n_units + 1) * p.disk_spacing
        # rotation about `axis` by κs: the centre line moves towards axis × e_z
        toward = np.cross(axis, [0.0, 0.0, 1.0])
        expected = np.outer((1.0 - np.cos(kappa * arc)) / kappa, toward)
        expected[:, 2] = np.sin(kappa * arc) / kappa + p.base_length  # disk 0 sits on the rigid base stretch
        assert np.allclose(s.disk_positions, expected, atol=1e-9)
        assert np.allclose(s.curvatures, kappa * axis[:2], rtol=1e-9)
        assert np.allclose(s.twists, 0.0, atol=1e-12)


def test_tip_torque_twists_by_tau_L_over_GJ():
    p = _params("single")
    L, tau = p.backbone_length, 5.0  # N·mm
    for params in (p, dataclasses.replace(p, backbone_GJ=2.0 * torsional_stiffness(p))):
        GJ = torsional_stiffness(params)
        s = solve_statics_cosserat(np.zeros(3), params, tip_load=[0, 0, 0, 0, 0, tau], gravity=False, tol=FINE)
        phi = tau * L / GJ
        assert s.total_twist == pytest.approx(phi, rel=1e-9)
        assert np.allclose(s.twists, tau * p.disk_spacing / GJ, rtol=1e-9)
        c, si = math.cos(phi), math.sin(phi)
        assert np.allclose(s.tip_frame[:3, :3], [[c, -si, 0], [si, c, 0], [0, 0, 1]], atol=1e-9)
        assert np.allclose(s.tip_position, [0.0, 0.0, p.overall_length], atol=1e-9)  # twisting alone does not bend


ACTUATIONS = [  # base tensions (N) of the dual arm (shafts 1-6 at 0°, 120°, 240°, 60°, 300°, 180°) and wrist
    ([10.3, 1.7, 1.7, 8.6, 1.7, 1.7], (0.0, 0.0, 0.0)),  # bent sideways (+x): gravity twists it
    ([1.7, 1.7, 1.7, 1.7, 1.7, 10.3], (0.4, -1.0, 0.2)),
    ([6.0, 12.0, 3.0, 9.0, 15.0, 4.0], (-0.8, 2.5, 0.0)),
    ([14.0, 2.5, 7.5, 3.0, 5.0, 11.0], (1.2, 0.3, 0.5)),
]


@pytest.mark.parametrize("gravity", [False, True])
def test_rigid_torsion_reproduces_the_pcc_solver(gravity):
    """With GJ → ∞ the rod cannot twist, like the PCC arcs: what is left is the variation of the
    curvature within a 12.5 mm unit. Over 200 env-like actuations (motor tensions 2-20 N, any
    wrist pose) that leaves at most 0.89 % of the length (1.27 mm) at the dual arm's tip, median
    0.25 %, gravity on or off (scripts/bench_hybrid_arm_cosserat.py): the bound checked here, on
    every disk, is 1 %."""
    p = _params()
    length = p.backbone_length + p.wrist_length
    for t, wrist in ACTUATIONS:
        pcc = solve_statics(t, p, gravity=gravity, wrist=wrist, tol=1e-9)
        rod = solve_statics_cosserat(t, _rigid(p), gravity=gravity, wrist=wrist, tol=1e-9)
        assert pcc.converged and rod.converged
        assert np.abs(rod.twists).max() < 1e-4
        assert np.linalg.norm(rod.disk_positions - pcc.disk_positions, axis=-1).max() < 0.01 * length


@pytest.mark.parametrize(("gravity", "factor"), [(False, 8.0), (True, 3.0)])
def test_rigid_torsion_difference_is_the_within_unit_curvature(gravity, factor):
    """Halving the unit length (twice the disks of half the mass, the same arm) shrinks the gap
    between PCC and the rigid-torsion rod by ~17 without gravity and ~4 with it (fourth and
    second order in the unit length): the gap is the PCC discretization, nothing else."""
    tensions = np.array([[9.0, 4.0, 2.0], [3.0, 2.0, 12.0]])  # shafts 4, 5, 6 at 60°, 300°, 180°
    gaps = []
    for k in (5, 10):
        p = _params("single", disks_per_segment=(k,), disk_spacing=62.5 / k, disk_mass=2.4 * 5 / k)
        for t in tensions:
            pcc = solve_statics(t, p, gravity=gravity, tol=1e-10)
            rod = solve_statics_cosserat(t, _rigid(p), gravity=gravity, tol=1e-10, steps_per_unit=6)
            gaps.append(np.linalg.norm(rod.tip_position - pcc.tip_position))
    coarse, fine = np.array(gaps[:2]), np.array(gaps[2:])
    assert np.all(coarse > 5e-3) and np.all(fine < coarse / factor)


def test_sideways_bend_twists_under_gravity_and_sags_further_than_pcc():
    """The issue's finding: bent sideways (+x), the weight has a moment about the backbone's own
    axis, the backbone twists, and the tip drops below the PCC prediction (by ~11 mm here)."""
    p = _params()
    t, wrist = ACTUATIONS[0]
    pcc = solve_statics(t, p, wrist=wrist)
    rod = solve_statics_cosserat(t, p, wrist=wrist)
    rigid = solve_statics_cosserat(t, _rigid(p), wrist=wrist)
    assert rod.converged and abs(rod.total_twist) > 0.05  # rad
    assert rod.tip_position[1] < pcc.tip_position[1] - 5.0  # mm
    assert abs(rigid.tip_position[1] - pcc.tip_position[1]) < 1.0
    # without gravity the same actuation barely twists and the two models agree closely
    flat = solve_statics_cosserat(t, p, wrist=wrist, gravity=False)
    assert abs(flat.total_twist) < 1e-3
    assert np.linalg.norm(flat.tip_position - solve_statics(t, p, wrist=wrist, gravity=False).tip_position) < 1.0


def test_mirror_symmetry_in_the_gravity_plane():
    """Shafts at 90°, 210°, 330° are symmetric about the y-z plane (gravity's): equal tensions on
    the mirrored pair give an untwisted in-plane bend; swapping them mirrors x and the twist."""
    p = _params("single", shaft_angles=(90.0, 210.0, 330.0))
    s = solve_statics_cosserat([2.0, 8.0, 8.0], p, tol=1e-10)
    assert abs(s.total_twist) < 1e-10 and np.abs(s.disk_positions[:, 0]).max() < 1e-9
    a = solve_statics_cosserat([2.0, 10.0, 2.0], p, tol=1e-10)
    b = solve_statics_cosserat([2.0, 2.0, 10.0], p, tol=1e-10)
    assert abs(a.total_twist) > 1e-3
    assert b.total_twist == pytest.approx(-a.total_twist, rel=1e-7)
    assert np.allclose(b.disk_positions * [-1.0, 1.0, 1.0], a.disk_positions, atol=1e-8)


def test_equilibrium_is_a_minimum_of_the_potential_energy_below_pcc():
    """The jump conditions are force and moment balance; the potential energy (elastic + shaft
    work + weights − tip work) is derived independently. At the solution it is stationary in
    every direction of the unknowns and curves upwards; elsewhere it is not stationary. PCC
    shapes are a subset of the rod's (no twist, constant curvature per unit), so the rod's
    minimum lies below the PCC equilibrium's energy, and the free rod's below the rigid one's."""
    p = _params()
    t, wrist = ACTUATIONS[1]
    load = [0.05, -0.1, 0.02]
    kw = {"tip_load": load, "wrist": wrist, "steps_per_unit": 8}
    s = solve_statics_cosserat(t, p, tol=1e-10, **kw)
    rng = np.random.default_rng(0)
    directions = rng.normal(size=(6,) + s.internal_loads.shape)
    directions /= np.linalg.norm(directions, axis=(-2, -1), keepdims=True)
    eps = 1e-3

    def slope_and_curvature(y):
        e0 = cosserat_potential_energy(y, t, p, **kw)
        ep = cosserat_potential_energy(y + eps * directions, t, p, **kw)
        em = cosserat_potential_energy(y - eps * directions, t, p, **kw)
        return (ep - em) / (2 * eps), (ep + em - 2 * e0) / eps**2

    slope, curvature = slope_and_curvature(s.internal_loads)
    assert np.abs(slope).max() < 1e-5 and np.all(curvature > 1e-3)
    off, _ = slope_and_curvature(s.internal_loads + 0.5 * rng.normal(size=s.internal_loads.shape))
    assert np.abs(off).max() > 1e-3

    rigid = solve_statics_cosserat(t, _rigid(p), tol=1e-10, **kw)
    pcc = solve_statics(t, p, tip_load=load, wrist=wrist, tol=1e-10)
    e_rod = cosserat_potential_energy(s.internal_loads, t, p, **kw)
    e_rigid = cosserat_potential_energy(rigid.internal_loads, t, _rigid(p), **kw)
    e_pcc = potential_energy(pcc.curvatures, t, p, tip_load=load, wrist=wrist)
    assert e_rod < e_rigid - 0.1  # twisting lowers the energy by a lot here ...
    assert e_rigid < e_pcc - 1e-3  # ... varying the curvature within the units by a little


def test_residual_function_is_zero_at_the_solution():
    p = _params()
    t, wrist = ACTUATIONS[2]
    s = solve_statics_cosserat(t, p, wrist=wrist)
    r = cosserat_residual(s.internal_loads, t, p, wrist=wrist)
    assert r.shape == (p.n_units, 6)
    assert np.abs(r).max() == pytest.approx(s.residual, rel=1e-6, abs=1e-12) and s.residual <= 1e-6
    assert np.abs(cosserat_residual(s.internal_loads * 1.01, t, p, wrist=wrist)).max() > 1e-2


def test_batch_equals_one_by_one_with_per_element_loads_wrists_and_params():
    base = _params()
    params = [base, dataclasses.replace(base, backbone_E=50e3), base, dataclasses.replace(base, wrist_mass=6.0)]
    tensions = np.array([t for t, _ in ACTUATIONS])
    wrists = np.array([w for _, w in ACTUATIONS])
    loads = np.array([[0.0, -0.05, 0.0], [0.02, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.1, -0.05]])
    insertion = np.array([0.0, 10.0, 25.0, 60.0])
    batch = solve_statics_cosserat(tensions, stack_params(params), tip_load=loads, wrist=wrists, insertion=insertion)
    assert isinstance(batch, CosseratArmState) and len(batch) == 4 and batch.converged.shape == (4,)
    for i in range(4):
        one = solve_statics_cosserat(tensions[i], params[i], tip_load=loads[i], wrist=wrists[i], insertion=insertion[i])
        assert one.converged and batch.converged[i]
        assert np.allclose(batch.disk_frames[i], one.disk_frames, atol=1e-8)
        assert np.allclose(batch.tip_frame[i], one.tip_frame, atol=1e-8)
        assert batch.twists[i] == pytest.approx(one.twists, abs=1e-10)
        assert np.allclose(batch.state(i).tip_position, one.tip_position, atol=1e-8)
    assert np.allclose(batch.disk_positions[:, 0, 2], insertion + base.base_length)


def test_warm_starts_from_a_cosserat_or_a_pcc_state():
    p = _params()
    t, wrist = ACTUATIONS[3]
    cold = solve_statics_cosserat(t, p, wrist=wrist, tol=1e-9)
    nearby = np.asarray(t) + 0.3
    ref = solve_statics_cosserat(nearby, p, wrist=wrist, tol=1e-9)
    warm = solve_statics_cosserat(nearby, p, wrist=wrist, guess=cold, tol=1e-9)
    from_pcc = solve_statics_cosserat(nearby, p, wrist=wrist, guess=solve_statics(nearby, p, wrist=wrist), tol=1e-9)
    for s in (warm, from_pcc):
        assert s.converged and s.iterations < ref.iterations
        assert np.allclose(s.tip_position, ref.tip_position, atol=1e-6)
    for guess in (cold.internal_loads, cold.curvatures):  # loads, or PCC-style curvatures
        s = solve_statics_cosserat(nearby, p, wrist=wrist, guess=guess, tol=1e-9)
        assert s.converged and np.allclose(s.tip_position, ref.tip_position, atol=1e-6)


def test_failures_are_reported_per_element_and_never_nan():
    p = _params()
    t = np.array([np.zeros(6), ACTUATIONS[2][0]])
    # tol below what floating point reaches: the loaded element fails, the unloaded straight one
    # (residual exactly zero) converges
    s = solve_statics_cosserat(t, p, gravity=False, tol=1e-300, max_iter=3)
    assert s.converged.tolist() == [True, False]
    assert np.all(np.isfinite(s.disk_frames)) and np.all(np.isfinite(s.residual))
    assert s.residual[1] < 1e-3  # the best iterate is kept, not a diverged one
    ok = solve_statics_cosserat(t[1], p, gravity=False)
    assert np.allclose(s.tip_position[1], ok.tip_position, atol=1e-3)


def test_rejects_bad_inputs():
    p = _params()
    with pytest.raises(ValueError, match="6 entries"):
        solve_statics_cosserat(np.ones(5), p)
    with pytest.raises(ValueError, match="only pull"):
        solve_statics_cosserat(-np.ones(6), p)
    with pytest.raises(ValueError, match="insertion"):
        solve_statics_cosserat(np.ones(6), p, insertion=100.0)
    with pytest.raises(ValueError, match="pitch"):
        solve_statics_cosserat(np.ones(6), p, wrist=(3.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="internal loads"):
        solve_statics_cosserat(np.ones(6), p, guess=np.zeros((3, 6)))
    with pytest.raises(ValueError, match="backbone_GJ"):
        torsional_stiffness(dataclasses.replace(p, backbone_GJ=-1.0))


# --- selecting the model: solve_statics(kinematics=), the backend and the envs ------------------
def test_solve_statics_dispatches_on_kinematics():

    from cj_envs.models.hybrid_arm import KINEMATICS, solve_statics, solve_statics_batch

    assert KINEMATICS == ("pcc", "cosserat")
    p = HybridArmParams()
    t = np.array([6.0, 2.0, 2.0, 4.0, 2.0, 2.0])
    rod = solve_statics(t, p, kinematics="cosserat")
    direct = solve_statics_cosserat(t, p)
    assert isinstance(rod, CosseratArmState) and rod.converged
    np.testing.assert_allclose(rod.tip_frame, direct.tip_frame, atol=1e-12)
    pcc = solve_statics(t, p)
    assert not isinstance(pcc, CosseratArmState)
    assert np.linalg.norm(rod.tip_position - pcc.tip_position) > 0.1  # gravity twists the rod: not PCC
    batch = solve_statics_batch(np.stack([t, t[::-1]]), p, kinematics="cosserat")
    np.testing.assert_allclose(batch.tip_frame[0], rod.tip_frame, atol=1e-8)
    with pytest.raises(ValueError, match="kinematics"):
        solve_statics(t, p, kinematics="kirchhoff")
    # the new params: GJ derived from E and ν unless given; a stiffer GJ twists less
    stiff = dataclasses.replace(p, backbone_GJ=1e3 * torsional_stiffness(p))
    assert abs(solve_statics(t, stiff, kinematics="cosserat").total_twist) < abs(rod.total_twist)
    with pytest.raises(ValueError, match="backbone_GJ"):
        dataclasses.replace(p, backbone_GJ=-1.0)
    with pytest.raises(ValueError, match="backbone_poisson"):
        dataclasses.replace(p, backbone_poisson=0.7)


def test_envs_select_cosserat_through_backend_kwargs():
    import gymnasium as gym

    import cj_envs  # noqa: F401
    from cj_envs.randomization import Randomizer

    env = gym.make("cj_envs/HybridArmReach-v0", backend_kwargs={"kinematics": "cosserat"}, randomization="moderate")
    obs, info = env.reset(seed=1)
    assert env.unwrapped.backend.kinematics == "cosserat"
    assert isinstance(env.unwrapped.backend.state, CosseratArmState)
    for _ in range(3):
        obs, reward, *_ = env.step(env.action_space.sample())
    assert np.all(np.isfinite(obs)) and np.isfinite(reward)
    with pytest.raises(ValueError, match="kinematics"):
        gym.make("cj_envs/HybridArmReach-v0", backend_kwargs={"kinematics": "beam"})
    # ν is randomizable as the "torsion" group
    r = Randomizer({"torsion": {"dist": "uniform", "low": 0.8, "high": 1.2}}, HybridArmParams())
    params, draw = r.sample(np.random.default_rng(0))
    assert 0.8 * 0.33 <= params.backbone_poisson <= 1.2 * 0.33 and "torsion" in draw


def test_native_vector_env_with_cosserat_matches_sync():
    from vector_check import assert_matches_sync

    assert_matches_sync("cj_envs/HybridArmReach-v0", num_envs=3, steps=8, max_episode_steps=4,
                        randomization="moderate", backend_kwargs={"kinematics": "cosserat"}, reset_some_at=2)
