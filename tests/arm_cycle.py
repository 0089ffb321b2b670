"""What the tests of the arm's cyclic task share: the numbers of scenarios/arm_cyclic_pdplus.toml
(read from it and from the block's defaults, so the closed forms use what the run used) and the
plant's events of one cycle."""
import math
import tomllib

import numpy as np

from cosim.build import ROOT
from cosim.scenario import load_module

_scenario = tomllib.loads((ROOT / "scenarios" / "arm_cyclic_pdplus.toml").read_text())
_pd = {**load_module(ROOT / "controllers" / "arm_supervisor.py").ArmSupervisor.parameters,
       **_scenario["components"]["pd"]["parameters"]}
H = _scenario["time"]["step"]
TAU0, P, T_TAKEOFF, RAMP = _pd["tau0"], _pd["P"], _pd["t_takeoff"], _pd["ramp"]
LAMBDA_D, K_F, GAMMA1 = _pd["lambda_d"], _pd["K_f"], _pd["gamma1"]


def events(r, kind, lo=-math.inf, hi=math.inf):
    """Times of the arm's events of this kind in [lo, hi)."""
    return np.array([t for t, c, k, _ in r.events if c == "arm" and k == kind and lo <= t < hi])


def cycle_events(r, k, kind):
    """The arm's events of this kind in cycle k, [tau_0^k, tau_0^(k+1))."""
    return events(r, kind, TAU0 + k * P, TAU0 + (k + 1) * P)


def V_at_tau0(r, k):
    """V(tau_0^k) as the supervisor took it (its output just after the time event)."""
    return r["pd.V_tau0"][np.searchsorted(r.time, TAU0 + k * P + 0.1)]
