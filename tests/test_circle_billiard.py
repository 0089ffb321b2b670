"""CircleBilliard (L. Menini and A. Tornambe, "Asymptotic tracking of periodic trajectories for a
simple mechanical system subject to nonsmooth impacts", IEEE Transactions on Automatic Control
46(7), 1122-1126, 2001, eqs. 1-4) with u = 0: straight flights, elastic reflections.

The N-gon trajectory q_dN of Menini & Tornambe 2001, Sec. 2 (vertices cos(k beta), sin(k beta),
velocity 2 sin(beta/2) (cos(pi/2 + beta/2 + k beta), sin(pi/2 + beta/2 + k beta)), beta = 2 pi / N)
is an admissible motion with u = 0 that hits the circle at every integer time.
"""
from decimal import Decimal, localcontext
import math

import numpy as np
import pytest

from cosim.contract import KERNEL_PARAMETERS
from cosim.master import simulate_plant


def ngon_start(N):
    beta = 2 * np.pi / N
    speed = 2 * np.sin(beta / 2)
    return {"x0": 1.0, "y0": 0.0, "vx0": speed * np.cos(np.pi / 2 + beta / 2),
            "vy0": speed * np.sin(np.pi / 2 + beta / 2)}


@pytest.fixture
def billiard(open_fmu):
    return open_fmu("CircleBilliard")


GENERIC = {"x0": 0.1, "y0": -0.2, "vx0": 0.7, "vy0": 0.4}


def test_flights_are_straight_and_reflections_mirror(billiard):
    billiard.initialize(parameters=GENERIC)
    r = simulate_plant(billiard, 30.0, 0.05)
    x, y, vx, vy = r["x"], r["y"], r["vx"], r["vy"]
    impacts = r["impacts"].astype(int)
    assert impacts[-1] >= 10
    # within a flight the samples lie on q(t_k) + v_k (t - t_k), from the sample at the impact
    for k in range(1, impacts[-1]):
        idx = np.flatnonzero(impacts == k)
        i0 = idx[0]
        dt = r.time[idx] - r.time[i0]
        np.testing.assert_allclose(x[idx], x[i0] + vx[i0] * dt, atol=1e-12)
        np.testing.assert_allclose(y[idx], y[i0] + vy[i0] * dt, atol=1e-12)
        # at the impact point: on the circle, speed kept, normal component reversed, tangent kept
        assert abs(np.hypot(x[i0], y[i0]) - 1.0) < 1e-12
        n = np.array([x[i0], y[i0]])
        tangent = np.array([-n[1], n[0]])
        v_pre = np.array([r["vx_pre"][i0], r["vy_pre"][i0]])
        v_post = np.array([vx[i0], vy[i0]])
        assert abs(np.linalg.norm(v_post) - np.linalg.norm(v_pre)) < 1e-12
        assert abs(v_post @ n + v_pre @ n) < 1e-12
        assert abs(v_post @ tangent - v_pre @ tangent) < 1e-12
        assert v_pre @ n > 0  # it was leaving the disk
    assert np.max(np.hypot(x, y)) < 1.0 + 1e-12


def test_energy_and_angular_momentum_conserved_over_1000_impacts(billiard):
    billiard.initialize(parameters=GENERIC)
    r = simulate_plant(billiard, 2600.0, 1.0, outputs=["x", "y", "energy", "angular_momentum"])
    assert r["impacts"][-1] >= 1000
    for name in ("energy", "angular_momentum"):
        q = r[name]
        assert np.max(np.abs(q - q[0])) / abs(q[0]) < 1e-12, name


@pytest.mark.parametrize("N", [3, 5, 7])
def test_ngon_hits_the_circle_at_every_integer(billiard, N):
    billiard.initialize(parameters=ngon_start(N))
    periods = 50
    r = simulate_plant(billiard, periods * N + 0.5, 0.1, outputs=["x", "y"])
    t = r.impact_times()
    assert len(t) == periods * N
    np.testing.assert_allclose(t, np.arange(1, periods * N + 1), rtol=0, atol=1e-12)
    # and at the vertex cos(k beta), sin(k beta)
    k = np.arange(1, periods * N + 1)
    at = np.searchsorted(r.time, t)
    beta = 2 * np.pi / N
    np.testing.assert_allclose(r["x"][at], np.cos(k * beta), atol=1e-11)
    np.testing.assert_allclose(r["y"][at], np.sin(k * beta), atol=1e-11)


def exact_flight(q, v, a, R):
    """The flight under the constant acceleration a from q on the circle (rescaled onto it) at v,
    inward: q(T) = q + v T + a T^2 / 2 is exact, and |q(T)|^2 = R^2 is, over T > 0, the cubic
    |a|^2 T^3 / 4 + (v.a) T^2 + (|v|^2 + q.a) T + 2 q.v = 0, whose first root is found by Newton's
    method from 2 fdot / (-fddot), in 40-digit decimals. Returns T, q(T), v(T) as Decimals."""
    with localcontext() as ctx:
        ctx.prec = 40
        q, v, a, R = [Decimal(x) for x in q], [Decimal(x) for x in v], [Decimal(x) for x in a], Decimal(R)
        scale = R / (q[0] ** 2 + q[1] ** 2).sqrt()
        q = [x * scale for x in q]
        dot = lambda x, y: x[0] * y[0] + x[1] * y[1]
        c0, c1, c2, c3 = 2 * dot(q, v), dot(v, v) + dot(q, a), dot(v, a), dot(a, a) / 4
        T = -c0 / c1
        for _ in range(50):
            step = (((c3 * T + c2) * T + c1) * T + c0) / ((3 * c3 * T + 2 * c2) * T + c1)
            T -= step
            if abs(step) <= Decimal("1e-36") * T:
                break
        return T, [q[i] + v[i] * T + a[i] * T * T / 2 for i in range(2)], [v[i] + a[i] * T for i in range(2)]


def newton_impact(q, v_minus, e):
    """Newton's law on the circle (M = m I: the impulse along the normal q/|q|): the normal component
    reversed and scaled by e, the tangential one kept. In floats or (all arguments) Decimals."""
    with localcontext() as ctx:
        ctx.prec = 40
        k = (1 + e) * (q[0] * v_minus[0] + q[1] * v_minus[1]) / (q[0] ** 2 + q[1] ** 2)
        return np.array([v_minus[0] - k * q[0], v_minus[1] - k * q[1]])


E_SLIDE, Y0_SLIDE, UX_SLIDE = 0.5, 0.5, 1.0
ZENO_GAP = next(default for name, default, *_ in KERNEL_PARAMETERS if name == "zeno_gap")   # m, the kernel's


def sliding_run(billiard, stop):
    """From rest at (0, y0) with ux = 1 and e = 0.5 (m = R = 1): thrown obliquely at the circle."""
    billiard.initialize(parameters={"e": E_SLIDE, "x0": 0.0, "y0": Y0_SLIDE, "vx0": 0.0, "vy0": 0.0})
    billiard.set("ux", UX_SLIDE)
    return simulate_plant(billiard, stop, 0.01)


def test_accumulation_while_sliding_then_persistent_contact_on_the_circle(billiard):
    """A constant force ux = 1 throws the body obliquely at the circle with e = 0.5: the impacts
    accumulate while it slides, the contact closes, and it then slides frictionless on the
    curved constraint: |q| = R, energy m|v|^2/2 - ux x conserved, and the radial balance gives the
    contact force lambda = ux x / R + m |v|^2 / R (the gap's normal is -q/R)."""
    r = sliding_run(billiard, 20.0)
    closed = [t for t, _, kind, _ in r.events if kind == "contact closed"]
    assert len(closed) == 1 and r["impacts"][-1] > 5
    after = r.time > closed[0]
    assert after.sum() > 1500 and np.all(r["closed_circle"][after] == 1)
    x, y, vx, vy = r["x"][after], r["y"][after], r["vx"][after], r["vy"][after]
    assert np.max(np.abs(np.hypot(x, y) - 1.0)) < 1e-12
    assert np.max(np.abs(x * vx + y * vy)) < 1e-12          # velocity tangent to the circle
    energy = 0.5 * (vx ** 2 + vy ** 2) - x
    # the points are served from the dense output of the integrator's steps (order 4, its error of
    # the order of rtol = 1e-10), not from step ends (3e-10 measured; 1e-11 when every point was one)
    assert np.ptp(energy) < 5e-10
    np.testing.assert_allclose(r["lambda_circle"][after], x + vx ** 2 + vy ** 2, atol=1e-9)
    assert np.ptp(y) > 0.5                                   # it really slides, far along the circle
    assert not any(t > closed[0] for t, *_ in r.events)


def test_accumulation_on_the_curved_gap_ends_at_the_sum_of_its_exact_flights(billiard):
    """The impacts of the sliding accumulation (the test above) and where the kernel ends it.

    Every flight is an exact parabola (exact_flight), so each located impact is predicted from the
    recorded post-impact row of the one before: its time, and its pre-impact row (q, v-). The first
    one, from rest at (0, y0) under ux, is at x = sqrt(R^2 - y0^2) = ux t^2 / (2 m). The post-impact
    row is Newton's law with e from the pre-impact one, except at the last located impact N: there
    the next bounce would rise less than zeno_gap, the kernel sums the tail and holds the contact
    (its plastic limit: the normal velocity taken away, the tangential one kept).

    From the rows of impact k with v+ = Newton's law with e (q, v+, u): the gap's normal velocity
    fdot = -q.v+/R and its second derivative along the flight fddot = -(|v+|^2 + q.u/m)/R
    (|v+|^2 / R is the gap's curvature, the term (dW/dt) v). The next bounce rises fdot^2/(2|fddot|):
    N is the first impact where that is below zeno_gap (1.3e-10 m after impact 16, 3.2e-11 m after
    17), and exactly N impacts are located. The tail from impact N: the flight 2 fdot/(-fddot), and
    t_inf = t_N + (2 fdot/(-fddot)) / (1 - e), the geometric series of flights e^k times the first:
    the kernel's sum, reported as the contact closing. Without the curvature term it would move by
    9.0e-6 s. The series is exact for a constant normal acceleration; on the circle the flights
    are not quite that (the gap along one is a quartic in time, its tangential velocity turns), so
    the first-order sum differs from the sum of the exact flights (Newton's law with e at each, 85
    flights down to 1e-30 s) by O(|v| tau / R) of the tail tau = 3.2e-5 s: 3.0e-10 s measured. So
    the kernel's t_inf is checked twice: against the first-order formula to rounding, and against
    the exact accumulation point to the issue's 1e-9 s, which the curvature term exceeds 9000-fold.
    That bound stays the issue's, 3.4 times the 2.96e-10 s measured: the difference is the
    first-order sum's own error, O(|v| tau / R), not a rounding, and a bound closer to it would pin
    this one run's geometry rather than test the kernel (the formula is checked to rounding).
    """
    r = sliding_run(billiard, 3.0)
    impacts = r.at_events("plant")
    closed = r.event_times("plant", "contact closed")
    a = np.array([UX_SLIDE, 0.0])                   # u / m, m = 1
    pre = lambda i: (np.array([r["x"][i], r["y"][i]]), np.array([r["vx_pre"][i], r["vy_pre"][i]]))
    post = lambda i: np.array([r["vx"][i], r["vy"][i]])

    def gap_rates(i):
        """(fdot, fddot) of the gap just after impact row i, left by Newton's law with e (R = m = 1)."""
        q, v_minus = pre(i)
        v_plus = newton_impact(q, v_minus, E_SLIDE)
        return -q @ v_plus, -(v_plus @ v_plus + q @ a)

    # the number of impacts from the kernel's sum criterion: the first impact whose next bounce
    # would rise less than zeno_gap is the last one located
    rises = [fdot ** 2 / (2.0 * -fddot) for fdot, fddot in (gap_rates(i) for _, i in impacts)]
    N = next((k for k, rise in enumerate(rises, 1) if rise < ZENO_GAP), None)
    assert N is not None and N >= 2, rises
    print(f"\nthe next bounce rises {rises[N - 2]:.3e} m after impact {N - 1}, {rises[N - 1]:.3e} m after {N}")
    assert len(impacts) == N and len(closed) == 1 and closed[0] > impacts[-1][0]
    t1 = math.sqrt(2.0 * math.sqrt(1.0 - Y0_SLIDE ** 2) / UX_SLIDE)
    q1, v1 = pre(impacts[0][1])
    assert abs(impacts[0][0] - t1) <= 1e-15
    np.testing.assert_allclose(q1, [math.sqrt(1.0 - Y0_SLIDE ** 2), Y0_SLIDE], rtol=0, atol=1e-15)
    np.testing.assert_allclose(v1, [UX_SLIDE * t1, 0.0], rtol=0, atol=2e-15)
    # each located impact against the exact flight from the post-impact row of the one before: the
    # time to rounding of the gap (a position error delta, about one rounding of q, is a time error
    # delta / w at the normal speed w: 2.4e-12 s at the last, at 1.6e-5 m/s; |dt| w <= 1.5e-16 m),
    # and the pre-impact row on that parabola at the located time
    worst_gap = worst_row = 0.0
    for (t_prev, i_prev), (t_k, i_k) in zip(impacts, impacts[1:]):
        q_prev, v_prev = pre(i_prev)[0], post(i_prev)
        T = exact_flight(q_prev, v_prev, a, 1.0)[0]
        q, v_minus = pre(i_k)
        w = float(q @ v_minus)                      # the normal speed at the impact (R = 1)
        dt = float(Decimal(t_k) - Decimal(t_prev) - T)
        worst_gap = max(worst_gap, abs(dt) * w)
        assert abs(dt) * w <= 2e-15, (t_k, dt, w)
        s = t_k - t_prev
        row_error = max(np.abs(q - (q_prev + v_prev * s + a * s * s / 2)).max(), np.abs(v_minus - (v_prev + a * s)).max())
        worst_row = max(worst_row, row_error)
        assert row_error <= 5e-15, (t_k, row_error)
    print(f"\nimpacts against the exact flights: |dt| w at most {worst_gap:.2e} m, the rows off by {worst_row:.2e}")
    # both rows of every impact: Newton's law with e, the plastic limit at the last, and the
    # impulse along the inward normal -q/R that makes it, P = (1 + e) m q.v-/R (m = R = 1)
    for k, (t_k, i_k) in enumerate(impacts):
        q, v_minus = pre(i_k)
        e = E_SLIDE if k < len(impacts) - 1 else 0.0
        np.testing.assert_allclose(post(i_k), newton_impact(q, v_minus, e), rtol=0, atol=1e-15)
        P = (1.0 + e) * (q @ v_minus)
        assert abs(r["impulse_circle"][i_k] - P) <= 5e-15 * np.linalg.norm(v_minus), (t_k, P)   # 3.4e-16 |v-| measured
    # the tail from impact N
    t_N, i_N = impacts[-1]
    q, v_minus = pre(i_N)
    v_plus = newton_impact(q, v_minus, E_SLIDE)
    fdot, fddot = gap_rates(i_N)
    t_inf = t_N + 2.0 * fdot / -fddot / (1.0 - E_SLIDE)
    print(f"t_inf {closed[0]!r} s, the first-order formula's {float(t_inf)!r} s, the tail {closed[0] - t_N:.3e} s")
    assert abs(closed[0] - t_inf) <= 4e-15
    # the exact accumulation point: the exact flights from impact N, Newton's law with e at each
    t_exact, q_k, v_k, flights = Decimal(t_N), q, v_plus, 0
    while True:
        T, q_k, v_k = exact_flight(q_k, v_k, a, 1.0)
        t_exact += T
        flights += 1
        if T < Decimal("1e-30"):
            break
        v_k = newton_impact(q_k, v_k, Decimal(E_SLIDE))
    error = float(Decimal(closed[0]) - t_exact)
    print(f"the exact accumulation point {float(t_exact)!r} s ({flights} flights): the kernel's t_inf off by {error:.2e} s")
    assert abs(error) <= 1e-9
