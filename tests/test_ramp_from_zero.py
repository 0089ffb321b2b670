"""Inputs that start at exactly zero and ramp up, u(t) = slope t.

The issue: Juggler1D with its ball resting on the table and u(t) = slope t given through
fmi2SetRealInputDerivatives failed in fmi2DoStep with "50 events ... without progress in time
(chattering between contact modes)", erratically in the slope (0.5, 1, 2, 10, 10.79, 20, 50
failed; 5, 9, 9.81, 15, 100 passed). At t = 0 the contact has neither force nor acceleration; the
contact LCP now decides it at the next order in time.

Every plant with inputs (plant_src/*/model.toml with [[inputs]]) gets a ramp from exactly zero on
each input, from a state that rests on or touches its contacts, over a sweep of slopes of both
signs. The host does what the issue's host did: at every communication point it sets the value
(fmi2SetReal) and the slope (fmi2SetRealInputDerivatives, order 1) again. Each run must not fail,
and it must be right: a closed form where the plant has one (BouncingBall, Juggler1D, BacklashPair,
CircleBilliard, PlatePusher), else the energy balance against the input's work (Juggler2D,
Kangaroo, TwoLinkArm), integrated by Gauss-Legendre quadrature on communication points placed at
the nodes.
"""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim.master import simulate_plant

# the slopes of the issue: the first seven failed, the last five passed
ISSUE_SLOPES = [0.5, 1.0, 2.0, 10.0, 10.79, 20.0, 50.0, 5.0, 9.0, 9.81, 15.0, 100.0]
MORE_SLOPES = [1e-6, 1e-3, 0.1, 0.3, 3.0, 7.0, 12.5, 30.0, 75.0, 200.0, 1e3, 1e4, 1e6]
BOTH_SIGNS = ISSUE_SLOPES + [-s for s in ISSUE_SLOPES]
G = 9.81


def reader(fmu, names):
    """() -> {name: value} for the named variables, one FMI call per type."""
    groups = {}
    for n in names:
        v = fmu.variable(n)
        groups.setdefault(v.type, []).append((n, v.valueReference))
    get = {"Real": fmu.slave.getReal, "Integer": fmu.slave.getInteger, "Boolean": fmu.slave.getBoolean}

    def read():
        out = {}
        for typ, items in groups.items():
            out.update(zip((n for n, _ in items), get[typ]([vr for _, vr in items])))
        return out
    return read


def set_ramp(fmu, vr, slope, t):
    """u(t) = slope t from t on: the value and the first derivative, as the issue's host set them."""
    fmu.slave.setReal([vr], [slope * t])
    fmu.slave.setRealInputDerivatives([vr], [1], [slope])


def ramp(fmu, inp, slope, names, stop=1.0, n=100):
    """Steps an initialized FMU to `stop` in n doSteps with u = slope t set at every point; returns
    the times (0 and each point) and {name: values there}, the first row after initialization."""
    read, vr = reader(fmu, names), fmu.variable(inp).valueReference
    rows = [read()]
    for k in range(n):
        t0, t1 = stop * k / n, stop * (k + 1) / n
        set_ramp(fmu, vr, slope, t0)
        fmu.step(t0, t1 - t0)
        rows.append(read())
    return np.linspace(0.0, stop, n + 1), {name: np.array([r[name] for r in rows], dtype=float) for name in names}


def close_to(actual, expected, rel):
    """max |actual - expected| against rel x (1 + max |expected|)."""
    err = float(np.max(np.abs(np.asarray(actual) - np.asarray(expected))))
    return err <= rel * (1.0 + float(np.max(np.abs(expected)))), err


# ====================================================================== Juggler1D, the issue's plant

M1, M2 = 0.1, 1.0          # Juggler1D's defaults (model.toml)
JUGGLER = ["y1", "y2", "v1", "v2", "lambda", "gap_table", "in_contact", "impacts", "step_events",
           "step_start_closings", "t_event"]
AT_REST = {"y10": 0.0, "y20": 0.0, "v10": 0.0, "v20": 0.0}


def check_ball_on_table(t, r, slope):
    """The closed form of ball and table moving as one under u = slope t and gravity:
    (m1 + m2) y'' = u - (m1 + m2) g, so y1 = y2 = slope t^3 / (6 (m1 + m2)) - g t^2 / 2, and the
    ball's own equation m1 y1'' = -m1 g + lambda gives lambda = m1 u / (m1 + m2) >= 0."""
    m = M1 + M2
    y, v, lam = slope * t ** 3 / (6 * m) - G * t ** 2 / 2, slope * t ** 2 / (2 * m) - G * t, M1 * slope * t / m
    for name, exact in (("y1", y), ("y2", y), ("v1", v), ("v2", v)):
        ok, err = close_to(r[name], exact, 1e-13)
        assert ok, f"slope {slope}: {name} is off its closed form by {err:.3g}"
    ok, err = close_to(r["lambda"][1:], lam[1:], 1e-13)
    assert ok, f"slope {slope}: lambda is off m1 u / (m1 + m2) by {err:.3g}"
    # the ball never leaves the table nor sinks into it (rounding of y only)
    assert np.max(np.abs(r["gap_table"])) <= 4e-16 * (1.0 + np.max(np.abs(y)))
    assert r["impacts"][-1] == 0


@pytest.mark.parametrize("slope", ISSUE_SLOPES + MORE_SLOPES)
def test_juggler_ramp_from_zero_closes_at_t0_and_follows_the_closed_form(open_fmu, slope):
    # guards: the issue (fmi2DoStep failed for 0.5, 1, 2, 10, 10.79, 20, 50 with "50 events ...
    # without progress"); the contact decided at the next order at t = 0 (closed there, at the
    # start of the first doStep, and no other event in the run); the closed forms of y and lambda
    fmu = open_fmu("Juggler1D")
    fmu.initialize(parameters=AT_REST)
    t, r = ramp(fmu, "u", slope, JUGGLER)
    assert r["step_events"][1] == 1 and r["step_start_closings"][1] == 1 and r["t_event"][1] == 0.0
    assert np.all(r["in_contact"][1:] == 1)
    assert np.all(r["step_events"][2:] == 0), "an event after the closing at t = 0 (chattering?)"
    check_ball_on_table(t, r, slope)


@pytest.mark.parametrize("slope", ISSUE_SLOPES)
def test_juggler_ramp_set_once_is_served_and_follows_the_closed_form(open_fmu, slope):
    # guards: the same ramp given once at t = 0 (the polynomial continues, steps reach past the
    # points and the points are served from the dense output), through the master with event
    # location: the one event is the closing at t = 0, and the closed forms hold at every sample
    fmu = open_fmu("Juggler1D")
    fmu.initialize(parameters=AT_REST, stop_time=1.0)
    set_ramp(fmu, fmu.variable("u").valueReference, slope, 0.0)
    r = simulate_plant(fmu, 1.0, 0.01, outputs=["y1", "y2", "v1", "v2", "lambda", "gap_table", "in_contact"])
    assert [(e.t, str(e.kind)) for e in r.events if e.kind != "start"] == [(0.0, "contact closed")]
    assert len(r.time) == 101 and np.all(r["in_contact"][1:] == 1)
    check_ball_on_table(r.time, {n: r[n] for n in r.names}, slope)


@pytest.mark.parametrize("slope", [-s for s in ISSUE_SLOPES] + [-1e-6, -1e3])
def test_juggler_ramp_downward_leaves_the_ball_in_free_fall(open_fmu, slope):
    # guards: a pull from zero (the table falls faster than g) opens the contact at once: never
    # closed, no event; y1 = -g t^2/2 and y2 = slope t^3/(6 m2) - g t^2/2 exactly
    fmu = open_fmu("Juggler1D")
    fmu.initialize(parameters=AT_REST)
    t, r = ramp(fmu, "u", slope, JUGGLER)
    assert np.all(r["in_contact"] == 0) and np.all(r["step_events"] == 0) and r["impacts"][-1] == 0
    assert np.all(r["lambda"] == 0.0)
    for name, exact in (("y1", -G * t ** 2 / 2), ("y2", slope * t ** 3 / (6 * M2) - G * t ** 2 / 2),
                        ("v1", -G * t), ("v2", slope * t ** 2 / (2 * M2) - G * t)):
        ok, err = close_to(r[name], exact, 1e-13)
        assert ok, f"slope {slope}: {name} off by {err:.3g}"
    assert np.all(r["gap_table"] >= 0.0)


def test_juggler_zero_input_falls_together_without_events(open_fmu):
    # guards: slope 0, neither force nor acceleration at any order: ball and table fall together,
    # gap exactly 0, lambda 0, and no chattering of the contact mode (at most the decision at t = 0)
    fmu = open_fmu("Juggler1D")
    fmu.initialize(parameters=AT_REST)
    t, r = ramp(fmu, "u", 0.0, JUGGLER)
    assert np.sum(r["step_events"]) <= 1 and r["impacts"][-1] == 0
    assert np.all(r["gap_table"] == 0.0) and np.all(r["lambda"] == 0.0)
    for name in ("y1", "y2"):
        assert close_to(r[name], -G * t ** 2 / 2, 1e-13)[0]


@pytest.mark.parametrize("slope", [1e-9, 1e-12])
def test_juggler_ramp_below_resolution_still_keeps_the_ball_on_the_table(open_fmu, slope):
    # guards: a slope whose push over T_NEXT_ORDER = 1e-7 s is below the rounding of the table's
    # weight (slope 1e-7 < ulp(m2 g) / 2, slope < 8.9e-9 N/s) is seen by the longer look-ahead
    # (1e-5 s, 1e-3 s); where even that is below rounding the contact must still close by the first
    # communication point, and the motion is the closed form to rounding (the penetration before
    # is O(slope t^3 / m2) < 1e-15 m)
    fmu = open_fmu("Juggler1D")
    fmu.initialize(parameters=AT_REST)
    t, r = ramp(fmu, "u", slope, JUGGLER)
    assert 0.0 <= r["t_event"][1] <= 0.01 and np.all(r["in_contact"][1:] == 1)
    if slope * 1e-3 > 2 * np.spacing(G):     # seen at 1e-3 s: closed at t = 0
        assert r["t_event"][1] == 0.0
    assert np.all(r["step_events"][2:] == 0)
    check_ball_on_table(t, r, slope)


# ====================================================================== the other plants: closed forms

def first_nonzero(values):
    """Index of the first sample where `values` becomes nonzero (len if never)."""
    nz = np.flatnonzero(values)
    return int(nz[0]) if len(nz) else len(values)


@pytest.mark.parametrize("g", [0.0, G])
@pytest.mark.parametrize("slope", BOTH_SIGNS)
def test_bouncing_ball_resting_on_the_floor(open_fmu, g, slope):
    # guards: BouncingBall at rest on the floor, F = slope t. With g = 0 the contact has neither
    # force nor acceleration at t = 0 (the issue's case): a push into the floor closes it at t = 0
    # with lambda = -F, a pull lifts the ball off at once, h = F t^2 / (6 m) = slope t^3 / (6 m).
    # With g = 9.81 it rests pressed, lambda = m g - F, until F = m g at t_l = m g / slope, and
    # then h = slope (t - t_l)^3 / (6 m), the detachment located at t_l.
    fmu = open_fmu("BouncingBall")
    fmu.initialize(parameters={"h0": 0.0, "v0": 0.0, "g": g, "e": 0.5})
    m = fmu.get("m")
    t, r = ramp(fmu, "F", slope, ["h", "v", "lambda", "in_contact", "impacts", "t_event", "step_start_closings"])
    assert r["impacts"][-1] == 0
    t_l = m * g / slope if slope > 0 else math.inf      # 0 for g = 0: it leaves at once
    pressed = t < t_l
    h_exact = np.where(pressed, 0.0, slope * np.clip(t - t_l, 0.0, None) ** 3 / (6 * m))
    lam_exact = np.where(pressed, m * g - slope * t, 0.0)
    for name, exact in (("h", h_exact), ("lambda", lam_exact)):
        ok, err = close_to(r[name][1:], exact[1:], 1e-14)       # 7e-16 measured
        assert ok, f"{name} off the closed form by {err:.3g}"
    away = np.abs(t - t_l) > 1e-9
    assert np.all(r["in_contact"][1:][away[1:]] == pressed[1:][away[1:]])
    if g == 0.0 and slope < 0:
        assert r["step_start_closings"][1] == 1 and r["t_event"][-1] == 0.0    # closed at t = 0
    if g and t_l < 1.0:
        assert abs(r["t_event"][-1] - t_l) < 1e-12                          # the lift-off instant


@pytest.mark.parametrize("slope", BOTH_SIGNS)
def test_backlash_pair_from_the_left_face(open_fmu, slope):
    # guards: BacklashPair with the object resting on the robot's left face (q1 = q2 = 0) and the
    # robot pushed by F = slope t: a push closes the face at t = 0 and both move as one,
    # q = slope t^3 / (6 (m1 + m2)), lambda = m1 F / (m1 + m2); a pull leaves the object at rest
    # until the right face reaches it at t* = (6 m2 L / |slope|)^(1/3). Always (the contacts are
    # internal): momentum m1 v1 + m2 v2 = slope t^2 / 2, and 0 <= q1 - q2 <= L.
    fmu = open_fmu("BacklashPair")
    fmu.initialize(parameters={"q10": 0.0, "v10": 0.0, "q20": 0.0, "v20": 0.0})
    m1, m2, L = fmu.get("m1"), fmu.get("m2"), fmu.get("L")
    t, r = ramp(fmu, "F", slope, ["q1", "q2", "v1", "v2", "lambda_left", "closed_left", "gap_left",
                                  "gap_right", "impacts", "t_step_event", "step_start_closings"])
    p = m1 * r["v1"] + m2 * r["v2"]
    ok, err = close_to(p, slope * t ** 2 / 2, 1e-14)               # 5.6e-16 measured
    assert ok, f"momentum off the impulse of F by {err:.3g}"
    assert np.min(r["gap_left"]) >= -1e-12 and np.min(r["gap_right"]) >= -1e-12
    if slope > 0:
        q = slope * t ** 3 / (6 * (m1 + m2))
        assert r["step_start_closings"][1] == 1 and np.all(r["closed_left"][1:] == 1) and r["impacts"][-1] == 0
        assert close_to(r["q1"], q, 1e-13)[0] and close_to(r["q2"], q, 1e-13)[0]
        assert close_to(r["lambda_left"][1:], m1 * slope * t[1:] / (m1 + m2), 1e-13)[0]
    else:
        t_star = (6 * m2 * L / -slope) ** (1 / 3)
        before = t < t_star
        assert np.all(r["closed_left"] == 0)
        assert np.all(r["q1"][before] == 0.0)
        assert close_to(r["q2"][before], slope * t[before] ** 3 / (6 * m2), 1e-13)[0]
        if t_star < 1.0:
            k = first_nonzero(r["impacts"])
            assert abs(r["t_step_event"][k] - t_star) < 1e-12     # the first impact, on the right face
        else:
            assert r["impacts"][-1] == 0


def billiard_radial_reference(slope, t_samples, m=1.0, R=1.0, e=1.0):
    """x(t) of the billiard's ball pulled inward from (R, 0) by ux = slope t < 0: cubic flights
    along the x axis, x = x_k + v_k s + slope (t_k s^2 / 2 + s^3 / 6) / m (s = t - t_k), between
    impacts on x = -R and x = R where the velocity is reflected (Newton's law on the axis)."""
    t_k, x_k, v_k, impacts, x_out, v_out = 0.0, R, 0.0, [], [], []
    a = slope / m

    def flight(s):
        return x_k + v_k * s + a * (t_k * s ** 2 / 2 + s ** 3 / 6), v_k + a * (t_k * s + s ** 2 / 2)
    for t in t_samples:
        while True:
            # the next wall: the smallest real root s > 0 of x(s) = +-R (Newton-refined)
            best = math.inf
            for wall in (-R, R):
                for s in np.roots([a / 6, a * t_k / 2, v_k, x_k - wall]):
                    if abs(s.imag) < 1e-9 and s.real > 1e-9:
                        s = s.real
                        for _ in range(3):
                            x, v = flight(s)
                            s -= (x - wall) / v
                        best = min(best, s)
            if t_k + best > t:
                break
            x, v = flight(best)
            t_k, x_k, v_k = t_k + best, (R if x > 0 else -R), -e * v
            impacts.append(t_k)
        x, v = flight(t - t_k)
        x_out.append(x)
        v_out.append(v)
    return np.array(x_out), np.array(v_out), impacts


@pytest.mark.parametrize("slope", BOTH_SIGNS + [-1e3])
def test_circle_billiard_radial_ramp_from_the_rim(open_fmu, slope):
    # guards: CircleBilliard (e = 1) at rest on the rim at (R, 0), ux = slope t: a push outward
    # closes the rim contact at t = 0 and holds the ball there with lambda = ux; a pull inward
    # gives cubic flights across the disk with reflections at x = -R and R (reference above):
    # x, vx and the impact instants, y = 0 exactly
    fmu = open_fmu("CircleBilliard")
    fmu.initialize(parameters={"x0": 1.0, "y0": 0.0, "vx0": 0.0, "vy0": 0.0, "e": 1.0})
    t, r = ramp(fmu, "ux", slope, ["x", "vx", "y", "vy", "lambda_circle", "closed_circle", "impacts",
                                   "t_step_event", "step_start_closings"])
    assert np.all(r["y"] == 0.0) and np.all(r["vy"] == 0.0)
    if slope > 0:
        assert r["step_start_closings"][1] == 1 and np.all(r["closed_circle"][1:] == 1)
        assert np.all(r["x"] == 1.0) and np.all(r["vx"] == 0.0)
        assert close_to(r["lambda_circle"][1:], slope * t[1:], 1e-13)[0]
        return
    x, v, impacts = billiard_radial_reference(slope, t)
    assert r["impacts"][-1] == len(impacts)
    for name, exact in (("x", x), ("vx", v)):
        ok, err = close_to(r[name], exact, 1e-12)               # 1.8e-13 measured
        assert ok, f"{name} off the reference by {err:.3g}"
    # the first impact inside each step that had one (t_step_event) against the reference's
    for k in np.flatnonzero(np.diff(r["impacts"]) > 0) + 1:
        assert abs(r["t_step_event"][k] - impacts[int(r["impacts"][k - 1])]) < 1e-13   # 2.3e-15 measured


@pytest.mark.parametrize("slope", BOTH_SIGNS)
def test_circle_billiard_tangential_ramp_slides_along_the_rim(open_fmu, slope):
    # guards: CircleBilliard at rest on the rim at (R, 0), uy = slope t: the ball slides along the
    # rim, m R phi'' = uy cos(phi), pressed by lambda = uy sin(phi) + m R phi'^2 >= 0 (reference:
    # DOP853 at rtol 1e-13). At t = 0 force and acceleration of the contact vanish to fourth
    # order in t; the run must still hold the ball on the rim: r = R, no impact, phi and lambda
    # of the reference
    fmu = open_fmu("CircleBilliard")
    fmu.initialize(parameters={"x0": 1.0, "y0": 0.0, "vx0": 0.0, "vy0": 0.0})
    m, R = fmu.get("m"), fmu.get("R")
    t, r = ramp(fmu, "uy", slope, ["x", "y", "vx", "vy", "lambda_circle", "closed_circle", "impacts", "gap_circle",
                                  "t_event"])
    ref = solve_ivp(lambda s, z: [z[1], slope * s * math.cos(z[0]) / (m * R)], (0.0, 1.0), [0.0, 0.0],
                    method="DOP853", rtol=1e-13, atol=1e-15, t_eval=t)
    phi, dphi = ref.y
    # the contact closes at t = 0 on every grid (decided where the force first appears: the
    # next-order look-ahead grows until it is decided; at 1e-7 s the force is O(1e-28))
    assert r["impacts"][-1] == 0 and np.all(r["closed_circle"][1:] == 1) and r["t_event"][1] == 0.0
    assert np.min(r["gap_circle"]) >= -1e-13
    ok, err = close_to(np.arctan2(r["y"], r["x"]), phi, 1e-9)
    assert ok, f"phi off the sliding reference by {err:.3g}"
    lam = slope * t * np.sin(phi) + m * R * dphi ** 2
    closed = r["closed_circle"] == 1
    ok, err = close_to(r["lambda_circle"][closed], lam[closed], 1e-8)
    assert ok, f"lambda off the reference by {err:.3g}"


@pytest.mark.parametrize("inp", ["u1", "u2"])
@pytest.mark.parametrize("slope", BOTH_SIGNS)
def test_plate_pusher_from_the_corner(open_fmu, inp, slope):
    # guards: PlatePusher with the puck at the origin touching both plates (zeta1 = zeta2 = 0, the
    # plates' normals at 45 and 135 degrees), plate i pushed by u_i = slope t: a push closes plate
    # i at t = 0 and moves plate and puck as one along n_i, zeta_i = slope t^3 / (6 (m_i + m3)),
    # (x, y) = zeta_i n_i, lambda_i = m3 u_i / (m_i + m3), while the puck slides along the other
    # plate with no force; a pull retracts plate i alone, zeta_i = slope t^3 / (6 m_i)
    fmu = open_fmu("PlatePusher")
    fmu.initialize(parameters={"zeta10": 0.0, "zeta20": 0.0, "x0": 0.0, "y0": 0.0})
    i = int(inp[1])
    mi, m3, th = fmu.get(f"m{i}"), fmu.get("m3"), fmu.get(f"theta{i}")
    other = 3 - i
    t, r = ramp(fmu, inp, slope, ["x", "y", "zeta1", "zeta2", "lambda_plate1", "lambda_plate2", "closed_plate1",
                                  "closed_plate2", "impacts", "gap_plate1", "gap_plate2"])
    assert r["impacts"][-1] == 0
    assert np.max(np.abs(r[f"zeta{other}"])) <= 1e-15
    assert np.min(r["gap_plate1"]) >= -1e-13 and np.min(r["gap_plate2"]) >= -1e-13
    if slope > 0:
        z = slope * t ** 3 / (6 * (mi + m3))
        assert np.all(r[f"closed_plate{i}"][1:] == 1)
        assert close_to(r[f"zeta{i}"], z, 1e-13)[0]
        assert close_to(r["x"], z * math.cos(th), 1e-13)[0] and close_to(r["y"], z * math.sin(th), 1e-13)[0]
        lam = m3 * slope * t / (mi + m3)
        assert close_to(r[f"lambda_plate{i}"][1:], lam[1:], 1e-13)[0]
        assert np.max(np.abs(r[f"lambda_plate{other}"])) <= 1e-12 * (1 + lam.max())
    else:
        assert close_to(r[f"zeta{i}"], slope * t ** 3 / (6 * mi), 1e-13)[0]
        assert np.all(r["x"] == 0.0) and np.all(r["y"] == 0.0)
        assert np.all(r[f"closed_plate{i}"] == 0)


# ====================================================================== the other plants: energy balance

GX, GW = np.polynomial.legendre.leggauss(6)


def energy_balance(fmu, inp, slope, names, energy, power, seg=0.02, stop=1.0):
    """Steps to the 6 Gauss-Legendre nodes of every segment of `seg` s and to its end, u = slope t
    set at every point; returns the worst |E(b) - E(a) - integral of u P| over the segments
    without events, relative to the largest energy or work seen, the fraction of segments checked,
    and the values at the segment ends. P is the velocity the input does work on."""
    read, vr = reader(fmu, names + ["step_events"]), fmu.variable(inp).valueReference
    x = read()
    n = round(stop / seg)
    scale, W, worst, checked, ends = abs(energy(x)), 0.0, 0.0, 0, [x]
    t = 0.0
    for k in range(n):
        b = stop * (k + 1) / n
        e_a, w_seg, events, tc = energy(x), 0.0, 0, t
        for ti, wi in zip(t + (b - t) * (GX + 1) / 2, GW * (b - t) / 2):
            set_ramp(fmu, vr, slope, tc)
            fmu.step(tc, ti - tc)
            tc, x = ti, read()
            events += x["step_events"]
            w_seg += wi * slope * ti * power(x)
        set_ramp(fmu, vr, slope, tc)
        fmu.step(tc, b - tc)
        x = read()
        events += x["step_events"]
        W += w_seg
        scale = max(scale, abs(energy(x)), abs(W))
        if not events:
            checked += 1
            worst = max(worst, abs(energy(x) - e_a - w_seg))
        ends.append(x)
        t = b
    return worst / (scale or 1.0), checked / n, {name: np.array([e[name] for e in ends]) for name in names}


def juggler2d_energy(fmu, locked):
    m1, I2, m2, g = (fmu.get(n) for n in ("m1", "I2", "m2", "g"))
    return lambda x: (0.5 * (m1 * (x["vx"] ** 2 + x["vy"] ** 2) + I2 * x["omega"] ** 2
                             + (0.0 if locked else m2 * x["VY"] ** 2)) + m1 * g * x["y"])


def kangaroo_energy(fmu):
    m1, I1, I2, g = (fmu.get(n) for n in ("m1", "I1", "I2", "g"))
    return lambda x: (0.5 * (m1 * (x["vx"] ** 2 + x["vy"] ** 2) + I1 * x["omega1"] ** 2 + I2 * x["omega2"] ** 2)
                      + m1 * g * x["y"])


CORNER = {"theta10": 0.9, "theta20": -1.8}     # the end effector on the ground: y = l1 sin(0.9) + l2 sin(-0.9) = 0
ENERGY_CASES = {
    # name: (plant, start, input, the velocity its input does work on; Kangaroo's u acts on leg and body)
    "Juggler2D-u1": ("Juggler2D", {"x0": 0.2, "y0": 0.0}, "u1", "omega"),
    "Juggler2D-free-u1": ("Juggler2D", {"x0": 0.2, "y0": 0.0, "lock_Y": False}, "u1", "omega"),
    "Juggler2D-free-u2": ("Juggler2D", {"x0": 0.2, "y0": 0.0, "lock_Y": False}, "u2", "VY"),
    "Kangaroo-u": ("Kangaroo", {"x0": 0.0, "vx0": 0.0, "y0": 0.5, "theta10": -math.pi / 2}, "u", None),
    "TwoLinkArm-tau1": ("TwoLinkArm", CORNER, "tau1", "omega1"),
    "TwoLinkArm-tau2": ("TwoLinkArm", CORNER, "tau2", "omega2"),
    "TwoLinkArm-corner-tau1": ("TwoLinkArm", {**CORNER, "wall": True, "x_w": math.cos(0.9)}, "tau1", "omega1"),
    "TwoLinkArm-corner-tau2": ("TwoLinkArm", {**CORNER, "wall": True, "x_w": math.cos(0.9)}, "tau2", "omega2"),
}
STATE = {"Juggler2D": ["x", "y", "theta", "Y", "vx", "vy", "omega", "VY", "gap_face1"],
         "Kangaroo": ["x", "y", "theta1", "theta2", "vx", "vy", "omega1", "omega2", "gap_ground"],
         "TwoLinkArm": ["theta1", "theta2", "omega1", "omega2", "energy", "gap_ground", "gap_wall"]}


@pytest.mark.parametrize("case", list(ENERGY_CASES))
def test_ramp_from_rest_on_contact_balances_energy_against_the_input_work(open_fmu, case):
    # guards: Juggler2D (ball resting on the table, Y locked or free), Kangaroo (standing on its
    # leg, straight down) and TwoLinkArm (end effector resting on the ground; in the corner of
    # ground and wall) under a ramp from zero on each input, over the issue's slopes of both
    # signs: no run fails, and over every segment without an event the energy changes by the
    # input's work to 1e-9 (impacts, closings and detachments in the run are allowed; most
    # segments must be checked); no gap goes below -1e-10 m
    plant, start, inp, works_on = ENERGY_CASES[case]
    fmu = open_fmu(plant)
    for slope in BOTH_SIGNS:
        fmu.initialize(parameters=start, stop_time=1.0)
        if plant == "Juggler2D":
            energy = juggler2d_energy(fmu, start.get("lock_Y", True))
        elif plant == "Kangaroo":
            energy = kangaroo_energy(fmu)
        else:
            energy = lambda x: x["energy"]      # noqa: E731 (the plant's own output)
        if plant == "Kangaroo":
            power = lambda x: x["omega1"] - x["omega2"]     # noqa: E731 (u acts on the leg, -u on the body)
        else:
            power = lambda x, v=works_on: x[v]      # noqa: E731
        rel, frac, ends = energy_balance(fmu, inp, slope, STATE[plant], energy, power)
        assert rel <= 1e-10, f"{case}, slope {slope}: energy off the input's work by {rel:.3g} (relative)"
        assert frac >= 0.5, f"{case}, slope {slope}: only {frac:.0%} of the segments free of events"
        for gap in (g for g in STATE[plant] if g.startswith("gap_")):
            if plant == "TwoLinkArm" and gap == "gap_wall" and not start.get("wall"):
                continue
            assert np.min(ends[gap]) >= -1e-12, f"{case}, slope {slope}: {gap} = {np.min(ends[gap]):.3g}"
        if plant == "Kangaroo":          # frictionless ground, impacts leave x' alone
            assert np.all(ends["x"] == 0.0) and np.all(ends["vx"] == 0.0)
        if plant == "Juggler2D" and start.get("lock_Y", True):
            assert np.all(ends["Y"] == 0.0) and np.all(ends["VY"] == 0.0)
