"""TwoLinkArm (bourgeot-brogliato 2005, Sec. 5; parameters of the Siconos example): the kernel on a
plant with a nonlinear inertia matrix, M12 != 0. Energy balance of the model itself, Moreau's
impact law's energy loss (eq. 4), and the jump of the tangential coordinate (eq. 36)."""
import numpy as np
import pytest

from cosim.master import simulate_plant

P = dict(l1=0.5, l2=0.5, m1=1.0, m2=1.0, I1=1.0, I2=1.0)


def joint_inertia(t2):
    l1, l2, m1, m2, I1, I2 = (P[k] for k in ("l1", "l2", "m1", "m2", "I1", "I2"))
    M22 = I2 + m2 * l2 ** 2 / 4
    M12 = M22 + m2 * l1 * l2 * np.cos(t2) / 2
    M11 = m1 * l1 ** 2 / 4 + I1 + I2 + m2 * (l1 ** 2 + l2 ** 2 / 4 + l1 * l2 * np.cos(t2))
    return np.array([[M11, M12], [M12, M22]])


def task_jacobian(t1, t2):
    """d(y, x)/d(theta1, theta2): the coordinates q = (y, x) of Sec. 5, normal first."""
    l1, l2 = P["l1"], P["l2"]
    a = t1 + t2
    return np.array([[l1 * np.cos(t1) + l2 * np.cos(a), l2 * np.cos(a)],
                     [-l1 * np.sin(t1) - l2 * np.sin(a), -l2 * np.sin(a)]])


def test_the_falling_arm_conserves_energy_with_elastic_impacts(open_fmu):
    """No torque, e_n = 1: the mechanical energy (kinetic in M(q) + potential) is constant through
    flight and impacts, which checks M, the Coriolis terms and gravity against each other."""
    arm = open_fmu("TwoLinkArm")
    arm.initialize(parameters={**P, "en": 1.0})
    r = simulate_plant(arm, 2.0, 0.01, outputs=["energy", "y"])
    assert r["impacts"][-1] >= 1
    assert np.ptp(r["energy"]) / abs(r["energy"][0]) < 1e-9
    assert r["y"].min() > -1e-12


@pytest.mark.parametrize("en", [0.0, 0.4, 0.7])
def test_impact_loses_the_energy_of_eq_4_and_jumps_the_tangent_as_eq_36(open_fmu, en):
    arm = open_fmu("TwoLinkArm")
    arm.initialize(parameters={**P, "en": en})
    r = simulate_plant(arm, 1.5, 0.01)
    i = np.flatnonzero(r.time == r.impact_times()[0])[-1]
    t1, t2 = r["theta1"][i], r["theta2"][i]
    pre = np.array([r["omega1_pre"][i], r["omega2_pre"][i]])
    post = np.array([r["omega1"][i], r["omega2"][i]])
    M = joint_inertia(t2)
    dq = post - pre
    dT = 0.5 * post @ M @ post - 0.5 * pre @ M @ pre
    # eq. (4): T+ - T- = -1/2 (1 - e)/(1 + e) dq^T M dq
    assert abs(dT + 0.5 * (1 - en) / (1 + en) * dq @ M @ dq) < 1e-12
    # eq. (36) in q = (y, x): M_task = J^-T M J^-1; dy' = -(1 + e) y'-, dx' = (1 + e) M22^-1 M12 y'-
    J = task_jacobian(t1, t2)
    Jinv = np.linalg.inv(J)
    Mt = Jinv.T @ M @ Jinv
    yd_pre, xd_pre = J @ pre
    yd_post, xd_post = J @ post
    assert yd_pre < 0
    assert abs((yd_post - yd_pre) + (1 + en) * yd_pre) < 1e-12
    assert abs((xd_post - xd_pre) - (1 + en) * Mt[0, 1] / Mt[1, 1] * yd_pre) < 1e-12
    assert abs(Mt[0, 1]) > 0.01                      # the coupling the paper's analysis is about
