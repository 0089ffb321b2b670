"""ClearancePair and the persistent-contact block on it: B. Brogliato, "Feedback control of
multibody systems with joint clearance and dynamic backlash: a tutorial", Multibody System
Dynamics 42(3), 283-315, 2018, Example 4 (pinv(E^) = (m1 + m2)/(m1^2 + m2^2) (-m2, m1)^T, the
projector's prefactor 1/(m1^2 + m2^2), the contact force (-beta, beta) in (18) and the reduced
dynamics (m1^2 + m2^2) q'' = m1 tau_bar1 + m2 tau_bar2 + (m2 - m1) beta, as corrected), Lemma 1
(eqs. 12-14) and Remark 6.

Expected values are derived here by hand from m1 q1'' = tau1 - m1 g - lambda1 + lambda2,
m2 q2'' = tau2 - m2 g + lambda1 - lambda2: on f1 = 0 the pair moves as one, with
a = (tau1 + tau2)/(m1 + m2) - g and lambda1 = (m2 tau1 - m1 tau2)/(m1 + m2), which is >= 0 iff
tau1 >= (m1/m2) tau2 (Ex. 4's contact condition)."""
import math

import numpy as np
import pytest

from cosim.build import ROOT
from cosim.scenario import Scenario, ScenarioError, load_module

PC = load_module(ROOT / "controllers" / "persistent_contact.py")
HELD = ROOT / "scenarios" / "clearance_persistent_contact.toml"
SWITCHING = ROOT / "scenarios" / "clearance_switching.toml"
M1, M2, L_, LL = 1.0, 0.5, 0.02, 0.1           # the scenarios' m1, m2, l, L


@pytest.mark.parametrize("m1, m2, g", [(1.0, 0.5, 0.0), (0.7, 1.9, 9.81)])
@pytest.mark.parametrize("tau", [(4.0, -1.0), (2.0, 0.5), (1.0, 1.0), (-3.0, -2.5)])
def test_ex4_contact_force_acceleration_and_condition(open_fmu, m1, m2, g, tau):
    """The plant alone, the load on stop 1 at rest, constant tau: lambda1, the common acceleration
    and which of Ex. 4's two outcomes (held iff tau1 > (m1/m2) tau2; else f1'' = tau2/m2 - tau1/m1)."""
    t1, t2 = tau
    pair = open_fmu("ClearancePair")
    pair.initialize(parameters=dict(m1=m1, m2=m2, g=g, l=0.02, L=0.1, q10=0.0, q20=0.02, tau1=t1, tau2=t2))
    pair.step(0.0, 0.01)
    held = t1 > m1 / m2 * t2
    lam = (m2 * t1 - m1 * t2) / (m1 + m2)
    assert pair.get("closed_f1") == held
    acc = [pair.output_derivative("v1"), pair.output_derivative("v2")]
    if held:
        a = (t1 + t2) / (m1 + m2) - g
        assert abs(pair.get("lambda_f1") - lam) < 1e-14
        np.testing.assert_allclose(acc, [a, a], rtol=0, atol=1e-14)
        assert abs(pair.get("gap_f1")) < 1e-15
    else:
        assert pair.get("lambda_f1") == 0.0 and lam < 0
        np.testing.assert_allclose(acc, [t1 / m1 - g, t2 / m2 - g], rtol=0, atol=1e-14)
        assert abs(pair.get("gap_f1") - (t2 / m2 - t1 / m1) * 0.01 ** 2 / 2) < 1e-15


def block(**kw):
    return PC.PersistentContact(**{**dict(plant="ClearancePair", actuators={"tau1": "q1", "tau2": "q2"},
                                          hold=["f1"], beta=2.0), **kw})


@pytest.mark.parametrize("m1, m2, g", [(1.0, 0.5, 0.0), (0.7, 1.9, 9.81)])
def test_ex4_lemma_1_in_closed_form(m1, m2, g):
    """E^ = (-m2, m1)/(m1 + m2), w^ = 0 (gravity too: it moves both alike), pinv(E^) =
    (m1 + m2)/(m1^2 + m2^2) (-m2, m1)^T, and Ex. 4's tau = (I - [[m2^2, -m1 m2], [-m1 m2, m1^2]]
    / (m1^2 + m2^2)) tau_bar + (m1 + m2)/(m1^2 + m2^2) (m2 beta, -m1 beta)."""
    beta = 1.7
    pc = block(plant_parameters=dict(m1=m1, m2=m2, g=g), beta=beta)
    law = pc.lemma1(0.3, np.array([0.1, 0.12]), np.array([0.5, 0.5]), pc.phases[0])
    np.testing.assert_allclose(law.E_hat, [[-m2 / (m1 + m2), m1 / (m1 + m2)]], rtol=0, atol=1e-15)
    np.testing.assert_allclose(law.w_hat, [0.0], rtol=0, atol=1e-14)
    s = m1 ** 2 + m2 ** 2
    np.testing.assert_allclose(law.E_pinv, [[-m2 * (m1 + m2) / s], [m1 * (m1 + m2) / s]], rtol=0, atol=1e-14)
    tau_bar = np.array([0.8, -2.1])
    P = np.eye(2) - np.array([[m2 ** 2, -m1 * m2], [-m1 * m2, m1 ** 2]]) / s
    expected = P @ tau_bar + (m1 + m2) / s * np.array([m2 * beta, -m1 * beta])
    tau = law.torque(tau_bar)
    np.testing.assert_allclose(tau, expected, rtol=0, atol=1e-13)
    # the plant's lambda1 and common acceleration under it: beta, and the corrected reduced dynamics
    assert abs((m2 * tau[0] - m1 * tau[1]) / (m1 + m2) - beta) < 1e-13
    assert abs((tau[0] + tau[1]) / (m1 + m2) - (m1 * tau_bar[0] + m2 * tau_bar[1] + (m2 - m1) * beta) / s) < 1e-13


def rows(r, t):
    """(row before, row after) of the event point at t."""
    before = np.flatnonzero((np.abs(r.time - t) < 1e-14) & (r.side == -1))
    after = np.flatnonzero((np.abs(r.time - t) < 1e-14) & (r.side == 1))
    assert len(before) == 1 and len(after) >= 1, t
    return before[0], after[-1]


def test_held_then_released():
    """clearance_persistent_contact.toml: lambda1 = beta = 2 while the pair accelerates at
    a = ((m2 - m1) beta + m1 tau_bar1 + m2 tau_bar2)/(m1^2 + m2^2) = 2 (q1 = t^2, q2 = q1 + l);
    at t_r = 0.5 the rows before and after the release; then q1'' = 1, q2'' = 2,
    f1 = (t - t_r)^2 / 2, and the impact on f2 at t_r + sqrt(2 (L - 2 l)), both its rows."""
    r = Scenario(HELD).run()
    t, post = r.time, r.side != -1
    a = ((M2 - M1) * 2.0 + M1 * 3.0 + M2 * 1.0) / (M1 ** 2 + M2 ** 2)     # the reduced dynamics, Ex. 4 (corrected)
    held = post & (t > 0) & (t < 0.5)
    assert held.sum() == 49
    assert np.abs(r["plant.lambda_f1"][held] - 2.0).max() < 1e-14
    assert np.abs(r["pc.beta_f1"][held] - 2.0).max() == 0.0
    assert np.abs(r["plant.q1"][held] - a * t[held] ** 2 / 2).max() < 1e-15
    assert np.abs(r["plant.q2"][held] - (L_ + a * t[held] ** 2 / 2)).max() < 1e-15
    assert np.abs(r["plant.v2"][held] - a * t[held]).max() < 1e-14
    assert (r["plant.closed_f1"][held] == 1).all()
    # tau = pinv(E^)(-beta) + P tau_bar = (1.2, -2.4) + (2.8, 1.4) (Ex. 4 with these numbers)
    assert np.abs(r["pc.tau1"][held] - 4.0).max() < 1e-14 and np.abs(r["pc.tau2"][held] + 1.0).max() < 1e-14
    b, af = rows(r, 0.5)
    assert r["plant.lambda_f1"][b] == pytest.approx(2.0, abs=1e-14) and r["plant.closed_f1"][b] == 1
    assert (r["plant.tau1"][b], r["plant.tau2"][b]) == pytest.approx((4.0, -1.0), abs=1e-14)
    assert r["plant.lambda_f1"][af] == 0.0 and (r["plant.tau1"][af], r["plant.tau2"][af]) == (1.0, 1.0)
    for k in (b, af):
        assert r["plant.v1"][k] == pytest.approx(1.0, abs=1e-14) and r["plant.v2"][k] == pytest.approx(1.0, abs=1e-14)
        assert abs(r["plant.gap_f1"][k]) < 1e-15
    t_imp = 0.5 + math.sqrt(2 * (LL - 2 * L_))
    free = post & (t > 0.5) & (t < t_imp)
    dt = t[free] - 0.5
    assert free.sum() == 34 and (r["plant.closed_f1"][free] == 0).all()
    assert np.abs(r["plant.gap_f1"][free] - dt ** 2 / 2).max() < 1e-14
    assert np.abs(r["plant.v1"][free] - (1 + dt)).max() < 1e-14
    assert np.abs(r["plant.v2"][free] - (1 + 2 * dt)).max() < 1e-14
    # the impact on f2: approach -w, w = sqrt(2 (L - 2 l)), rebound e w, momentum kept
    [(ti, _)] = r.at_events("plant")
    assert abs(ti - t_imp) < 1e-13
    b, af = rows(r, ti)
    w, e = t_imp - 0.5, 0.5
    v1, v2 = 1 + w, 1 + 2 * w
    # before it the approach velocities; after it the kernel keeps them in v_pre (on the row before,
    # v_pre is the last impact's before this one, as FMI 3.0 reads it: none here)
    assert (r["plant.v1"][b], r["plant.v2"][b]) == pytest.approx((v1, v2), abs=1e-14)
    assert (r["plant.v1_pre"][af], r["plant.v2_pre"][af]) == pytest.approx((v1, v2), abs=1e-14)
    assert r["plant.v1_pre"][b] == r["plant.v2_pre"][b] == 0.0
    assert (r["plant.v1"][af], r["plant.v2"][af]) == pytest.approx(
        (v1 + M2 / (M1 + M2) * (1 + e) * w, v2 - M1 / (M1 + M2) * (1 + e) * w), abs=1e-14)
    assert r["plant.v1"][af] - r["plant.v2"][af] == pytest.approx(e * w, abs=1e-14)
    assert r["plant.impulse_f2"][af] == pytest.approx(M1 * M2 / (M1 + M2) * (1 + e) * w, abs=1e-14)
    assert abs(r["plant.gap_f2"][af]) < 1e-15 and r["plant.impacts"][b] == 0 and r["plant.impacts"][af] == 1


def test_released_into_a_force_the_lcp_holds():
    """Variant lcp_holds: tau = (2, 0.5) after t_r meets Ex. 4's condition; lambda1 =
    (m2 tau1 - m1 tau2)/(m1 + m2) = 1/3 and the pair accelerates at 5/3 from v = 1."""
    r = Scenario(HELD, "lcp_holds").run()
    late = (r.side != -1) & (r.time > 0.5)
    assert late.sum() == 50
    assert np.abs(r["plant.lambda_f1"][late] - 1 / 3).max() < 1e-14
    assert np.abs(r["plant.v1"][late] - (1 + 5 / 3 * (r.time[late] - 0.5))).max() < 1e-13
    assert np.abs(r["plant.gap_f1"][late]).max() < 1e-15 and (r["plant.closed_f1"][late] == 1).all()
    assert [e.kind for e in r.events] == ["contact closed", "time"]


def test_pd_target_settles_where_the_pre_load_balances_it():
    """Variant pd_target: with tau_bar a PD to (q1*, q1* + l) the reduced dynamics
    (m1^2 + m2^2) q1'' = -(m1 + m2)(kp (q1 - q1*) + kd q1') + (m2 - m1) beta settles at
    q1* + (m2 - m1) beta / ((m1 + m2) kp); lambda1 = beta all along (the PD acts in Ker(E^))."""
    r = Scenario(HELD, "pd_target").run()
    post = (r.side != -1) & (r.time > 0)
    assert np.abs(r["plant.lambda_f1"][post] - 2.0).max() < 1e-14
    settled = post & (r.time > 5.5)
    assert np.abs(r["plant.q1"][settled] - (0.3 + (M2 - M1) * 2.0 / ((M1 + M2) * 30.0))).max() < 1e-11
    assert np.abs(r["plant.gap_f1"][post]).max() < 1e-15


def remark6(m1, m2, l, L, e, beta, t_s):
    """Remark 6's closed forms: F = (m1 + m2) beta / m2 on body 1 holds f1 with lambda1 = beta;
    from t_s, -F: s = q1 - q2 from -l at rest to -(L - l) under s'' = -a, a = F/m1, so t_1 =
    t_s + sqrt(2 (L - 2 l)/a), w = a (t_1 - t_s), impacts at t_k = t_1 + sum_{j<k} 2 w e^j / a,
    t_inf = t_1 + 2 w e / (a (1 - e)), then lambda2 = m2 F / (m1 + m2); the common velocity
    V(t) = (F t_s - F (t - t_s)) / (m1 + m2) (the total momentum under the external force)."""
    F = (m1 + m2) * beta / m2
    a = F / m1
    t1 = t_s + math.sqrt(2 * (L - 2 * l) / a)
    w = a * (t1 - t_s)
    t_inf = t1 + 2 * w * e / (a * (1 - e))
    impact = lambda k: t1 + 2 * w / a * sum(e ** j for j in range(1, k))
    V = lambda t: F * (2 * t_s - t) / (m1 + m2)
    return F, a, t1, w, t_inf, impact, V, m2 * F / (m1 + m2)


@pytest.mark.parametrize("params", [None, dict(m1=0.8, m2=1.6, e=0.7, beta=3.0)])
def test_remark6_switching(params):
    """clearance_switching.toml (and with other masses, e, beta): lambda1 = beta on f1; f1 opens
    at t_s = 0.5 (both rows); every simulated impact on f2 at t_k to 1e-11 (measured 3.5e-13) with the relative
    velocity -w e^(k-1) before it and w e^k after it (and the absolute velocities of the common
    motion V(t) +- the mass shares); f2 closes at t_inf to 2e-11 (measured 6.7e-13); then lambda2 = m2 F/(m1 + m2)
    and the pair moves as one at -F/(m1 + m2)."""
    p = {**dict(m1=M1, m2=M2, e=0.5, beta=1.0), **(params or {})}
    m1, m2, e, beta = p["m1"], p["m2"], p["e"], p["beta"]
    overrides = None
    if params:
        overrides = {"plant": dict(m1=m1, m2=m2, e=e),
                     "pc": dict(plant_parameters=dict(m1=m1, m2=m2, l=L_, L=LL, g=0.0), beta=beta)}
    r = Scenario(SWITCHING, overrides=overrides).run()
    F, a, t1, w, t_inf, impact, V, lam2 = remark6(m1, m2, L_, LL, e, beta, 0.5)
    t, post = r.time, r.side != -1
    held = post & (t > 0) & (t < 0.5)
    assert np.abs(r["plant.lambda_f1"][held] - beta).max() < 1e-14
    assert np.abs(r["pc.tau1"][held] - F).max() < 1e-13
    assert np.abs(r["plant.v1"][held] - F * t[held] / (m1 + m2)).max() < 1e-13
    b, af = rows(r, 0.5)
    assert r["plant.lambda_f1"][b] == pytest.approx(beta, abs=1e-14)
    assert r["plant.tau1"][b] == pytest.approx(F, abs=1e-13)
    assert r["plant.lambda_f1"][af] == 0.0 and r["plant.tau1"][af] == pytest.approx(-F, abs=1e-13)
    assert [(e_.t, e_.contact) for e_ in r.events if e_.kind == "detachment"] == [(0.5, "f1")]
    impacts = r.at_events("plant")
    assert len(impacts) >= 10
    for k, (tk, _) in enumerate(impacts, start=1):
        assert abs(tk - impact(k)) < 1e-11, k
        b, af = rows(r, tk)
        s_pre = r["plant.v1"][b] - r["plant.v2"][b]          # the row before: the approach velocities
        s_post = r["plant.v1"][af] - r["plant.v2"][af]
        assert abs(s_pre + w * e ** (k - 1)) < 1e-11, k
        assert abs(r["plant.v1"][b] - (V(tk) + m2 / (m1 + m2) * s_pre)) < 1e-13, k
        if k < len(impacts):          # the last simulated one ends in the kernel's summed tail
            assert abs(s_post - w * e ** k) < 1e-11, k
            assert abs(r["plant.v2"][af] - (V(tk) - m1 / (m1 + m2) * s_post)) < 1e-13, k
    closed = [(e_.t, e_.contact) for e_ in r.events if e_.kind == "contact closed"]
    assert len(closed) == 2 and closed[0] == (0.0, "f1") and closed[1][1] == "f2"
    assert abs(closed[1][0] - t_inf) < 2e-11
    b, af = rows(r, closed[1][0])
    for k in (b, af):
        assert abs(r["plant.v1"][k] - V(t_inf)) < 5e-11 and abs(r["plant.v2"][k] - V(t_inf)) < 5e-11
    assert r["plant.closed_f2"][af] == 1 and r["plant.lambda_f2"][af] == pytest.approx(lam2, abs=1e-14)
    late = post & (t > t_inf + 1e-6)
    assert late.sum() > 10
    assert np.abs(r["plant.lambda_f2"][late] - beta).max() < 1e-14    # lambda2 = m2 F/(m1 + m2) = beta
    assert np.abs(r["plant.v1"][late] - V(t[late])).max() < 1e-13 and np.abs(r["plant.gap_f2"][late]).max() < 1e-15


@pytest.mark.parametrize("kw, message", [
    (dict(hold=["f1", "f2"]), "PersistentContact: the gradients of the contacts f1, f2 are not linearly independent "
                              "at the start state (their Delassus matrix D = W M^-1 W^T is singular; Assumption 2 "
                              "of Brogliato 2018)"),
    (dict(actuators={"tau2": "q1"}), "PersistentContact: actuators.tau2 = 'q1', but the plant's input tau2 acts on "
                                     "q2 +1 (its column of T(q) at the start state), not on q1 alone"),
    (dict(plant="ClearancePairs"), "PersistentContact: no mechanics library for plant 'ClearancePairs'"),
    (dict(plant_parameters={"l": 0.06}), "PersistentContact: ClearancePair: L = 0.1 must exceed 2 l = 0.12"),
    (dict(actuators={}), "PersistentContact: actuators must be a table plant input = coordinate it acts on, e.g. "
                         "{ tau1 = \"q1\" } (inputs: tau1, tau2; coordinates: q1, q2)"),
])
def test_bad_parameters_are_one_sentence(kw, message):
    with pytest.raises(ValueError) as err:
        block(**kw)
    assert str(err.value).startswith(message), str(err.value)


def test_a_refused_block_is_a_scenario_message():
    with pytest.raises(ScenarioError, match=r"clearance_switching.toml: components.pc.parameters: PersistentContact: "
                                            r"the gradients of the contacts f1, f2 are not linearly independent"):
        Scenario(SWITCHING, overrides={"pc": {"hold": ["f1", "f2"]}}).master()
