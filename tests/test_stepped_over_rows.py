"""The row before an event that ends a step in which the policy stepped over earlier events of the
same plant (``events.min_interval``: an accumulation's impacts closer than it): the plant's discrete
outputs there are after those earlier events, so the record must not take them from the sample
before the step. The bouncing ball (e = 0.5, h0 = 1 m, g = 9.81) closes its contact at t_inf =
t_1 (1 + e)/(1 - e), t_1 = sqrt(2 h0/g); with min_interval = 0.2 s the impacts closer than that
to the last located one are stepped over, and the closing (always located) ends a step from the
grid point 1.35 s that holds impacts 9 to 17. A contact closing adds no impact: the impact counter is
the same on both rows of that event, in FMI 2.0 (rolled back and stepped) and FMI 3.0 (early return),
and equals the number of impacts the kernel simulates before it sums the tail: the first N whose
rebound rises e^(2N) h0 < zeno_gap, N = 17 for zeno_gap = 1e-10 m."""
import math

import numpy as np
import pytest

from conftest import ball_impact_time, ball_scenario
from cosim.contract import KERNEL_PARAMETERS, EventKind
from cosim.scenario import Scenario

E, H0, G = 0.5, 1.0, 9.81
ZENO_GAP = next(start for name, start, *_ in KERNEL_PARAMETERS if name == "zeno_gap")


@pytest.mark.parametrize("fmi", [2, 3])
def test_the_row_before_a_closing_after_stepped_over_impacts_shows_their_count(tmp_path, fmus, fmi):
    path = tmp_path / "ball.toml"
    path.write_text(ball_scenario(f"e = {E}, h0 = {H0}", stop=1.5, step=0.01, fmi=fmi)
                    + '[events]\nmin_interval = 0.2\n[record]\nsignals = ["ball.h", "ball.v", "ball.impacts"]\n')
    r = Scenario(path).run()
    t1 = math.sqrt(2 * H0 / G)
    [t_close] = r.event_times("ball", EventKind.CLOSED)
    assert abs(t_close - t1 * (1 + E) / (1 - E)) < 1e-13       # the tail summed (measured 1.6e-15 s)
    rows = np.flatnonzero(r.time == t_close)
    assert list(r.side[rows]) == [-1, 1]
    before, after = r["ball.impacts"][rows]
    located = r.event_times("ball", EventKind.IMPACT)
    print(f"\nFMI {fmi}: {len(located)} impacts logged, the counter {before:g} -> {after:g} at the closing "
          f"t = {t_close:.12f} s, {r['ball.impacts'][rows[0] - 1]:g} on the sample before the step")
    n = math.ceil(math.log(ZENO_GAP / H0) / (2 * math.log(E)))
    assert before == after == n == 17                          # none at the closing
    # (FMI 3.0 logs every impact; FMI 2.0 the first and last of each step, the others counted)
    assert len(located) == n if fmi == 3 else len(located) < n
    # the sample before the step: the impacts before it in closed form (8 before 1.35 s)
    t_prev = r.time[rows[0] - 1]
    assert r["ball.impacts"][rows[0] - 1] == sum(ball_impact_time(k, E, H0, G) < t_prev for k in range(1, n + 1)) == 8
