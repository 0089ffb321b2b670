"""TwoLinkArm's mechanics written here from its Lagrangian (J.-M. Bourgeot and B. Brogliato,
"Tracking control of complementarity Lagrangian systems", International Journal of Bifurcation and
Chaos 15(6), 1839-1866, 2005, Sec. 5), independently of the plant's C, with the parameters of
plant_src/two_link_arm/model.toml (read from it, so the closed forms use what the plant uses):
two links of length l_i, mass m_i at their middles and inertia I_i, joint angles q = (theta1,
theta2), the end effector's tip at (x, y), the ground's gap y(q)."""
import math
import tomllib

import numpy as np
from scipy.integrate import solve_ivp

from cosim.build import ROOT

_start = {p["name"]: p["start"] for p in
          tomllib.loads((ROOT / "plant_src" / "two_link_arm" / "model.toml").read_text())["parameters"] if "start" in p}
LINKS = {name: _start[name] for name in ("l1", "l2", "m1", "m2", "I1", "I2")}
L1, L2, M1, M2, I1, I2 = LINKS.values()
G = _start["g"]            # 9.8, the Siconos example's (not the ball's 9.81)
E_N = _start["en"]         # the ground's restitution


def mass(q):
    """M(q): it depends on theta2 only."""
    c2 = math.cos(q[1])
    m22 = I2 + M2 * L2 ** 2 / 4
    m12 = m22 + M2 * L1 * L2 * c2 / 2
    m11 = M1 * L1 ** 2 / 4 + I1 + I2 + M2 * (L1 ** 2 + L2 ** 2 / 4 + L1 * L2 * c2)
    return np.array([[m11, m12], [m12, m22]])


def potential(q, g=G):
    """V(q) of the two links (masses at their middles) under gravity g."""
    return g * (M1 * L1 / 2 * math.sin(q[0]) + M2 * (L1 * math.sin(q[0]) + L2 / 2 * math.sin(q[0] + q[1])))


def rhs(q, v, tau):
    """tau - (dM/dt) v + 1/2 d(v^T M v)/dq - dV/dq: M depends on theta2 only."""
    s2 = math.sin(q[1])
    dM = np.array([[-M2 * L1 * L2 * s2, -M2 * L1 * L2 * s2 / 2], [-M2 * L1 * L2 * s2 / 2, 0.0]])   # dM/dtheta2
    c1, c12 = math.cos(q[0]), math.cos(q[0] + q[1])
    dV = G * np.array([M1 * L1 / 2 * c1 + M2 * (L1 * c1 + L2 / 2 * c12), M2 * L2 / 2 * c12])
    return np.asarray(tau) - v[1] * dM @ v + np.array([0.0, 0.5 * v @ dM @ v]) - dV


def tip(q):
    """The end effector (x, y)."""
    a = q[0] + q[1]
    return np.array([L1 * math.cos(q[0]) + L2 * math.cos(a), L1 * math.sin(q[0]) + L2 * math.sin(a)])


def tip_jacobian(q):
    """d(x, y)/d(theta1, theta2); its row 1 is the ground's gradient W."""
    a = q[0] + q[1]
    return np.array([[-L1 * math.sin(q[0]) - L2 * math.sin(a), -L2 * math.sin(a)],
                     [L1 * math.cos(q[0]) + L2 * math.cos(a), L2 * math.cos(a)]])


def normal_curvature(q, v):
    """(d2y/dq2)(v, v) = (dW/dt) v: the tip's normal acceleration W q'' + this."""
    return -L1 * math.sin(q[0]) * v[0] ** 2 - L2 * math.sin(q[0] + q[1]) * (v[0] + v[1]) ** 2


def frictionless_impact(q, v_minus, e):
    """Newton's law on the ground alone, in the kinetic metric: (q'+, the tangential tip velocity
    after it, the kinetic energy it takes away)."""
    J = tip_jacobian(q)
    W, J_t = J[1], J[0]
    Mi = np.linalg.inv(mass(q))
    delassus = W @ Mi @ W
    v_plus = v_minus - (1 + e) * Mi @ W * (W @ v_minus) / delassus
    tangential = J_t @ v_minus - (1 + e) * (J_t @ Mi @ W) * (W @ v_minus) / delassus
    return v_plus, tangential, (1 - e * e) / 2 * (W @ v_minus) ** 2 / delassus


def flight(q, v, tau, t0, t1):
    """The arm in free flight under constant torques from (q, v) at t0 to t1: (q, v) then."""
    sol = solve_ivp(lambda t, y: np.r_[y[2:], np.linalg.solve(mass(y[:2]), rhs(y[:2], y[2:], tau))],
                    (t0, t1), np.r_[q, v], method="DOP853", rtol=1e-13, atol=1e-15)
    return sol.y[:2, -1], sol.y[2:, -1]
