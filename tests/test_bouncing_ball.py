"""BouncingBall against its closed form.

With h(0) = h0, h'(0) = 0 the ball first lands at t1 = sqrt(2 h0 / g) with speed g t1 and leaves
with v1 = e g t1; the k-th flight after that lasts 2 v1 e^(k-1) / g, so the impacts accumulate at
t_inf = t1 + 2 v1 / (g (1 - e)). From then on it rests: h = 0, v = 0, lambda = m g - F.
"""
import numpy as np
import pytest

from cosim.master import simulate_plant

G = 9.81


def closed_form_impacts(e, h0=1.0, n=30):
    t1 = np.sqrt(2 * h0 / G)
    v1 = e * G * t1
    flights = 2 * v1 * e ** np.arange(n - 1) / G
    return np.concatenate([[t1], t1 + np.cumsum(flights)]), t1 + 2 * v1 / (G * (1 - e))


@pytest.fixture
def ball(open_fmu):
    return open_fmu("BouncingBall")


@pytest.mark.parametrize("e", [0.5, 0.8, 0.95])
def test_impact_times_and_accumulation_match_closed_form(ball, e):
    # impacts are located until the next bounce would rise less than zeno_gap (1e-10 m): the
    # first k with h0 e^(2k) < zeno_gap (17, 52 and 225 for these e); the tail is then summed
    n = int(np.ceil(np.log(1e-10) / (2 * np.log(e))))
    expected, t_inf = closed_form_impacts(e, n=n)
    ball.initialize(parameters={"e": e})
    r = simulate_plant(ball, t_inf + 2.0, 0.01)
    located = r.impact_times()
    assert len(located) == n
    np.testing.assert_allclose(located, expected, rtol=0, atol=1e-12)
    closed = [t for t, _, kind, _ in r.events if kind == "contact closed"]
    assert len(closed) == 1
    assert abs(closed[0] - t_inf) < 1e-9


@pytest.mark.parametrize("e", [0.5, 0.8, 0.95])
def test_rest_after_accumulation_without_chatter(ball, e):
    _, t_inf = closed_form_impacts(e)
    ball.initialize(parameters={"e": e, "m": 2.0})
    r = simulate_plant(ball, t_inf + 3.0, 0.01)
    after = r.time > t_inf + 1e-9
    assert after.sum() > 250
    assert np.max(np.abs(r["h"][after])) < 1e-9
    assert np.max(np.abs(r["v"][after])) < 1e-9
    np.testing.assert_allclose(r["lambda"][after], 2.0 * G, rtol=0, atol=1e-9)
    assert np.all(r["in_contact"][after] == 1)
    assert np.all(r["in_contact"][r.time < t_inf - 1e-9] == 0)
    # no event and no impact once the contact has closed
    assert all(t <= t_inf + 1e-9 for t, *_ in r.events)
    assert np.ptp(r["impacts"][after]) == 0


def test_upward_force_lifts_off_at_the_right_instant(ball):
    """Resting ball, F(t) = k (t - ta): lambda = m g - F reaches 0 at t_lift = ta + m g / k, and
    then h = k (t - t_lift)^3 / (6 m) exactly (the input is applied as a polynomial in time)."""
    m, k, ta = 1.5, 20.0, 3.0
    ball.initialize(parameters={"e": 0.5, "m": m})
    simulate_plant(ball, ta, 0.01)
    assert ball.get("in_contact")
    ball.set("F", 0.0)
    ball.set_input_derivative("F", 1, k)
    r = simulate_plant(ball, ta + 2.0, 0.01)
    t_lift = ta + m * G / k
    detach = [t for t, _, kind, _ in r.events if kind == "detachment"]
    assert len(detach) == 1 and abs(detach[0] - t_lift) < 1e-9
    before = r.time < t_lift - 1e-9
    np.testing.assert_allclose(r["lambda"][before], m * G - k * (r.time[before] - ta), atol=1e-9)
    after = r.time > t_lift
    h_exact = k * (r.time[after] - t_lift) ** 3 / (6 * m)
    np.testing.assert_allclose(r["h"][after], h_exact, rtol=1e-9, atol=1e-12)
    assert not np.any(r["in_contact"][after])
    assert r["impacts"][-1] == r["impacts"][0]


def test_elastic_ball_conserves_energy_over_200_impacts(ball):
    period = 2 * np.sqrt(2 / G)
    ball.initialize(parameters={"e": 1.0})
    r = simulate_plant(ball, 200.25 * period, 0.05)
    assert r["impacts"][-1] == 200
    e0 = r["energy"][0]
    assert np.max(np.abs(r["energy"] - e0)) / e0 < 1e-12
    t_expected = np.sqrt(2 / G) + period * np.arange(200)
    # round-off only: about one ulp of t per impact
    np.testing.assert_allclose(r.impact_times(), t_expected, rtol=1e-13, atol=1e-12)


def test_fixed_grid_without_event_location_misses_the_instants(ball):
    """The same run with events not located: the samples jump over each impact; the impact
    counter still counts them (the FMU locates inside its step) but no sample sits on them."""
    expected, _ = closed_form_impacts(0.8, n=5)
    ball.initialize(parameters={"e": 0.8})
    r = simulate_plant(ball, 2.0, 0.01, locate_events=False)
    assert r.rollbacks == 0
    sample_times = set(np.round(r.time, 12))
    assert not any(round(t, 12) in sample_times for t in expected[:2])
    ball.initialize(parameters={"e": 0.8})
    r2 = simulate_plant(ball, 2.0, 0.01)
    np.testing.assert_allclose(r2.impact_times()[:2], expected[:2], atol=1e-12)


def test_impact_at_the_end_of_a_step_is_processed_not_skipped(ball):
    """A step that ends on the impact instant (as the master's rollback makes it) processes the
    impact within that step, whether the located root falls just inside or just outside it."""
    t1 = np.sqrt(2 / G)
    for t_end in (t1, np.nextafter(t1, 0), np.nextafter(t1, 1)):
        ball.initialize(parameters={"e": 0.8})
        ball.step(0.0, t_end)
        assert ball.get("impacts") == 1
        assert abs(ball.get("v") - 0.8 * G * t1) < 1e-12
        assert abs(ball.get("v_pre") + G * t1) < 1e-12
        assert abs(ball.get("t_event") - t1) < 1e-15
    ball.initialize(parameters={"e": 0.8})
    ball.step(0.0, t1 - 1e-9)
    assert ball.get("impacts") == 0 and ball.get("v") < 0
