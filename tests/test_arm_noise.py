"""scenarios/arm_noise.toml: the cyclic task with measurement noise on the controller's inputs
(controllers/sensor_noise.py). Two paths: with every sigma = 0 the run is bit-identical to
arm_cyclic_pdplus.toml with the force held one sample (the noise block samples lambda).
A closed form: on the ground the force error follows e_k = -K_f (e_(k-1) + n_(k-1)) - r_k with
the measured force lambda + n, n ~ N(0, sigma_lambda^2) white, so e is AR(1) with
std(e) = K_f sigma_lambda / sqrt(1 - K_f^2) (r, ~1e-4 N here, is negligible against it)."""
import math

import numpy as np

from cosim.build import ROOT
from cosim.scenario import Scenario

from arm_cycle import K_F, LAMBDA_D, P, T_TAKEOFF, V_at_tau0, cycle_events

SIGMA_LAMBDA = 0.05          # scenarios/arm_noise.toml


def _run(name, stop=None, **noise):
    sc = Scenario(ROOT / "scenarios" / name, overrides={"noise": noise} if noise else None)
    if stop is not None:
        sc.stop = stop
    return sc, sc.run()


def test_without_noise_the_run_is_the_noiseless_scenario_with_the_force_sampled_bit_for_bit(fmus, tmp_path):
    """The noise block computes its outputs once per communication point and samples lambda (it
    declares it so: the force depends on the torque the measurements set), so at sigma = 0 it is
    the noiseless scenario with the angles and rates passed through and the force held one more
    sample: arm_cyclic_pdplus with a sample-and-hold (tests/blocks.py:SampledGain, k = 1) between
    arm.lambda and pd.lambda, bit for bit."""
    held = tmp_path / "held_force.toml"
    held.write_text(f'base = "{ROOT / "scenarios" / "arm_cyclic_pdplus.toml"}"\n' + """connections = [
    "arm.theta1 -> pd.theta1", "arm.theta2 -> pd.theta2", "arm.omega1 -> pd.omega1", "arm.omega2 -> pd.omega2",
    "arm.lambda -> hold.y", "hold.u -> pd.lambda", "pd.tau1 -> arm.tau1", "pd.tau2 -> arm.tau2"]
[components.hold]
block = "tests/blocks.py:SampledGain"
""")
    _, a = _run("arm_noise.toml", stop=12.0, sigma_theta=0.0, sigma_omega=0.0, sigma_lambda=0.0)
    _, b = _run(held, stop=12.0)
    assert np.array_equal(a.time, b.time) and a.events == b.events and len(a.events) > 20
    for s in ("arm.y", "arm.x", "arm.lambda", "pd.V", "pd.phase", "pd.lambda"):
        assert np.array_equal(a[s], b[s]), s
    # between two grid points without an event, the measured force is the one of the previous point
    steady = np.flatnonzero((a.side[1:] == 0) & (a.side[:-1] == 0)) + 1
    assert len(steady) > 10000
    assert np.array_equal(a["noise.lambda_measured"][steady], a["arm.lambda"][steady - 1])


def test_the_seed_fixes_the_noise(fmus):
    _, a = _run("arm_noise.toml", stop=1.0)
    _, b = _run("arm_noise.toml", stop=1.0)
    _, c = _run("arm_noise.toml", stop=1.0, seed=2.0)
    assert np.array_equal(a["arm.x"], b["arm.x"]) and not np.array_equal(a["arm.x"], c["arm.x"])


def test_with_noise_every_cycle_still_closes_and_the_force_error_is_the_AR1_of_the_noise(fmus):
    sc, r = _run("arm_noise.toml")
    checks = sc.evaluate(r)
    assert all(c.passed for c in checks), [str(c) for c in checks]
    want = K_F * SIGMA_LAMBDA / math.sqrt(1 - K_F ** 2)
    for k in range(4):
        (t_inf,) = cycle_events(r, k, "contact closed")
        on = (r.side == 0) & (r.time > t_inf + 0.02) & (r.time < T_TAKEOFF + k * P)
        e = r["arm.lambda"][on] - LAMBDA_D
        assert on.sum() > 3000
        assert abs(e.std() / want - 1) < 0.06, (k, e.std(), want)
        assert abs(e.mean()) < 4 * want / math.sqrt(on.sum())
        V = V_at_tau0(r, k)
        if k:   # the noise sets V's floor now: far above the hold's 2.6e-8 J, still small
            assert 1e-7 < V < 1e-4
