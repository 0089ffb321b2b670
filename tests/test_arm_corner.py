"""Stabilization on the corner of the ground and a wall, J.-M. Bourgeot and B. Brogliato, "Tracking
control of complementarity Lagrangian systems", International Journal of Bifurcation and Chaos
15(6), 1839-1866, 2005, Sec. 6 (scenarios/arm_corner.toml, controllers/arm_corner.py). What is
checked:
  - the corner C = (0, x_w) is a codimension-2 singularity with kinetic angle <= pi/2 (Sec. 6's
    standing assumption): the inward normals n1 = (1, 0), n2 = (0, -1) of y >= 0, x_w - x >= 0 in
    q = (y, x) make an angle >= pi/2 in the metric M_t^-1, i.e. n1^T M_t^-1 n2 <= 0;
  - Sec. 6.1: both contacts close; then q'' = 0 and the contact forces balance the virtual spring
    to the target T beyond the corner, D^T lambda = gamma1 (C - T): lambda_ground = -gamma1 T_y,
    lambda_wall = gamma1 (T_x - x_w) (U_nc at rest with gravity compensated);
  - Sec. 6.3: with target A (alpha_1 = 0) the wall is reached, and between two impacts on the wall
    V decreases, V(t_(2(k+1))^-) < V(t_(2k)^+) (eqs. 50-52: the ground term vanishes with
    q_1d^1* = 0); after target B the ground presses with lambda = gamma1 d and the wall none.
"""
import functools

import numpy as np

from cosim.build import ROOT
from cosim.scenario import Scenario

from arm_mechanics import mass, tip_jacobian

GAMMA1, X_W, H = 8.0, 0.75, 1e-3


@functools.lru_cache(maxsize=None)          # each run is read by more than one test
def _run(variant=None):
    sc = Scenario(ROOT / "scenarios" / "arm_corner.toml", variant=variant)
    r = sc.run()
    checks = sc.evaluate(r)
    assert all(c.passed for c in checks), [str(c) for c in checks]
    return r


def test_the_corner_has_a_kinetic_angle_of_at_most_a_right_angle(fmus):
    r = _run()
    th1, th2 = r["arm.theta1"][-1], r["arm.theta2"][-1]       # the arm on the corner
    assert abs(r["arm.y"][-1]) < 1e-12 and abs(r["arm.x"][-1] - X_W) < 1e-12
    J = tip_jacobian((th1, th2))[::-1]                          # d(y, x)/d(theta1, theta2)
    Minv = J @ np.linalg.inv(mass((th1, th2))) @ J.T            # M_t^-1 = J M_theta^-1 J^T
    n1, n2 = np.array([1.0, 0.0]), np.array([0.0, -1.0])
    cos = n1 @ Minv @ n2 / np.sqrt((n1 @ Minv @ n1) * (n2 @ Minv @ n2))
    assert cos < 0                                               # angle between normals > pi/2
    print("kinetic angle of the corner:", np.degrees(np.pi - np.arccos(cos)), "deg")


def test_two_impact_strategy_reaches_the_corner_with_the_forces_of_the_virtual_spring(fmus):
    r = _run()
    Ty, Tx = r["pd.target_y"][-1], r["pd.target_x"][-1]
    np.testing.assert_allclose(r["arm.lambda"][-1], -GAMMA1 * Ty, rtol=1e-6)
    np.testing.assert_allclose(r["arm.lambda_wall"][-1], GAMMA1 * (Tx - X_W), rtol=1e-6)
    assert r["pd.phase"][-1] == 4.0
    closed = [t for t, c, k, _ in r.events if c == "arm" and k == "contact closed"]
    assert len(closed) == 2 and closed[1] - closed[0] < 0.5        # both accumulations end, close together


def test_targets_A_then_B_reach_the_wall_with_V_decreasing_between_wall_impacts_then_press_the_ground(fmus):
    r = _run("general")
    t_B = r.time[np.flatnonzero(r["pd.phase"] == 3)[0]]
    wall = []
    for t in [t for t, c, k, _ in r.events if c == "arm" and k == "impact" and t < t_B]:
        post = np.flatnonzero((r.time == t) & (r.side == 1))[0]
        if abs(r["arm.gap_wall"][post]) < 1e-9:
            before = np.flatnonzero((r.time < t) & (r.side == 0))[-1]      # V(t^-) to one step
            wall.append((t, r["pd.V"][before], r["pd.V"][post]))
    assert len(wall) >= 10
    pairs = [(a, b) for a, b in zip(wall[1:], wall[2:]) if b[0] - a[0] > 2 * H]   # after q_d's switch at t_0
    assert len(pairs) >= 8
    for a, b in pairs:
        assert b[1] < a[2], (a, b)
    # target B (-d, x_w): the ground carries the whole virtual spring, the wall nothing
    np.testing.assert_allclose(r["arm.lambda"][-1], -GAMMA1 * r["pd.target_y"][-1], rtol=1e-6)
    assert r["arm.lambda_wall"][-1] == 0.0
