"""Property tests (hypothesis) of the models where they are cheap: forward/inverse round trips,
rotations that keep unit lengths, mirror symmetry of the actuation, monotone transmissions.

They only call the models' public functions, on random inputs inside the models' ranges."""

from __future__ import annotations

import math

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from cj_envs.models import helical_joint as hj  # noqa: E402
from cj_envs.models import hybrid_arm as ha  # noqa: E402
from cj_envs.models import pneumatic_wrist as pw  # noqa: E402

FAST = settings(max_examples=60, deadline=None)
HELICAL = hj.HelicalJointParams()
F_MAX = hj.max_elastic_force(HELICAL)


def _force():
    """A cable force (N) in the elastic range, away from 0 (where the pulled cable switches)."""
    magnitude = st.floats(0.02 * F_MAX, F_MAX / math.sqrt(2.0))
    return st.tuples(st.sampled_from([-1.0, 1.0]), magnitude).map(lambda t: t[0] * t[1])


@FAST
@given(fx=_force(), fy=_force())
def test_helical_pulls_from_forces_invert_back_to_the_forces(fx, fy):
    # cables at +x, +y, −x, −y: the pulled one of each axis is the one on the side of its force
    dL = hj.cable_displacements(fx, fy, HELICAL)
    pull_x = dL[0] if fx > 0 else -dL[2]
    pull_y = dL[1] if fy > 0 else -dL[3]
    gx, gy = hj.forces_from_cable_pulls(pull_x, pull_y, HELICAL)
    assert float(gx) == pytest.approx(fx, rel=1e-9, abs=1e-9)
    assert float(gy) == pytest.approx(fy, rel=1e-9, abs=1e-9)


@FAST
@given(px=st.floats(-2.0, 2.0), py=st.floats(-2.0, 2.0))
def test_helical_forces_from_any_pulls_never_push(px, py):
    fx, fy = hj.forces_from_cable_pulls(px, py, HELICAL)
    # a cable pulls only towards its own side, and the pulled cable shortens by its pull
    assert float(fx) * px >= 0.0 and float(fy) * py >= 0.0
    dL = hj.cable_displacements(fx, fy, HELICAL)
    taut_x, taut_y = abs(float(fx)) > 0, abs(float(fy)) > 0
    if taut_x:
        assert (dL[0] if px > 0 else dL[2]) == pytest.approx(abs(px), rel=1e-9, abs=1e-12)
    if taut_y:
        assert (dL[1] if py > 0 else dL[3]) == pytest.approx(abs(py), rel=1e-9, abs=1e-12)


@FAST
@given(fx=_force(), fy=_force())
def test_helical_actuation_is_mirror_symmetric(fx, fy):
    dL = hj.cable_displacements(fx, fy, HELICAL)
    # mirroring x swaps the +x and −x cables, and the tip's x coordinate changes sign
    mirrored = hj.cable_displacements(-fx, fy, HELICAL)
    np.testing.assert_allclose(mirrored, dL[[2, 1, 0, 3]], rtol=1e-12, atol=1e-12)
    pose, pose_m = hj.tip_pose(fx, fy, HELICAL), hj.tip_pose(-fx, fy, HELICAL)
    np.testing.assert_allclose(pose_m[..., :3, 3], pose[..., :3, 3] * [-1.0, 1.0, 1.0], rtol=1e-9, atol=1e-9)
    # the bending angle depends on |F| only
    assert float(hj.bending_angle(fx, fy, HELICAL)) == pytest.approx(float(hj.bending_angle(fy, -fx, HELICAL)))


@FAST
@given(fx=_force(), fy=_force())
def test_helical_tip_pose_is_a_rigid_transform(fx, fy):
    T = hj.tip_pose(fx, fy, HELICAL)
    R = T[..., :3, :3]
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)


@FAST
@given(
    tension=st.floats(0.0, 50.0), more=st.floats(0.0, 20.0),
    mu=st.floats(0.0, 0.5), more_mu=st.floats(0.0, 0.5),
)
def test_hybrid_arm_transmitted_tension_is_monotone(tension, more, mu, more_mu):
    p = ha.HybridArmParams(guide_tube_mu=mu)
    p_rough = ha.HybridArmParams(guide_tube_mu=mu + more_mu)
    t = float(ha.transmitted_tension(tension, p))
    assert 0.0 <= t <= tension + 1e-12  # friction only loses tension
    assert float(ha.transmitted_tension(tension + more, p)) >= t  # more at the motor, more at the base
    assert float(ha.transmitted_tension(tension, p_rough)) <= t + 1e-12  # more friction, less tension
    assert float(ha.transmitted_tension(tension, ha.HybridArmParams(guide_tube_mu=0.0))) == pytest.approx(tension)


@FAST
@given(rx=st.floats(-2.0, 2.0), ry=st.floats(-2.0, 2.0), length=st.floats(1.0, 50.0))
def test_hybrid_arm_arc_transform_keeps_unit_lengths(rx, ry, length):
    T = ha.arc_transform([rx, ry], length)
    R = T[..., :3, :3]
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.eye(3), atol=1e-10)
    assert np.linalg.det(R) == pytest.approx(1.0)
    # a circular arc: its chord is no longer than its length
    assert np.linalg.norm(T[..., :3, 3]) <= length * (1 + 1e-12)


WRIST = pw.WristParams()


@FAST
@given(delta=st.floats(-math.pi + 1e-6, math.pi), theta=st.floats(1e-3, WRIST.theta_max))
def test_wrist_joint_position_inverts_wire_displacements(delta, theta):
    q = np.array([delta, theta])
    X = pw.wire_displacements(q, WRIST)
    np.testing.assert_allclose(pw.joint_position(X, WRIST), q, rtol=1e-9, atol=1e-9)
    # push-pull pairs: the opposite wires move by equal and opposite amounts
    assert X[0] == pytest.approx(-X[2]) and X[1] == pytest.approx(-X[3])


@FAST
@given(delta=st.floats(-math.pi, math.pi), theta=st.floats(0.0, WRIST.theta_max))
def test_wrist_wire_displacements_are_mirror_symmetric(delta, theta):
    X = pw.wire_displacements(np.array([delta, theta]), WRIST)
    # mirroring the bending direction about the x axis (δ → −δ) swaps nothing on the x wires
    # and reverses the y wires
    Xm = pw.wire_displacements(np.array([-delta, theta]), WRIST)
    np.testing.assert_allclose(Xm, X * [1.0, -1.0, 1.0, -1.0], atol=1e-12)
