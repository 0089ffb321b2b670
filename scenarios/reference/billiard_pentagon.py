"""Reference for scenarios/billiard_pentagon.toml, computed without cosim: the closed loop of
L. Menini and A. Tornambe, "Asymptotic tracking of periodic trajectories for a simple mechanical
system subject to nonsmooth impacts", IEEE Transactions on Automatic Control 46(7), 1122-1126, 2001,
eq. (12) and the billiard of eqs. (1)-(4) integrated by scipy (DOP853 at 1e-12) with the impacts on
|q| = 1 as terminal events and the elastic reflection applied there, the desired segment of q_dN
switched at the integers. Independent of the FMUs and of the master, it is the second path that the
scenario's tube check compares with.

    .venv/bin/python scenarios/reference/billiard_pentagon.py   # rewrites billiard_pentagon.csv
"""
import math
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

N, ALPHA, T0, T1, DT = 5, 6.0, -2.5, 10.5, 0.01   # T1 past the scenario's stop (10 s) by more than its time tolerances


def closed_loop(n=N, alpha=ALPHA, t0=T0, t1=T1, sample=DT):
    """Impact times and samples (t, x, y, vx, vy) of the closed loop from rest at the origin, on
    the grid and on both sides of every impact."""
    beta, speed = 2 * math.pi / n, 2 * math.sin(math.pi / n)

    def desired(t, k):
        hd = math.pi / 2 + beta / 2 + k * beta
        vd = np.array([speed * math.cos(hd), speed * math.sin(hd)])
        return np.array([math.cos(k * beta), math.sin(k * beta)]) + vd * (t - k), vd

    def rhs(t, y, k):
        qd, vd = desired(t, k)
        return np.concatenate([y[2:], -2 * alpha * (y[2:] - vd) - alpha ** 2 * (y[:2] - qd)])

    def gap(t, y, k):
        return 1 - y[0] ** 2 - y[1] ** 2
    gap.terminal, gap.direction = True, -1

    grid = t0 + sample * np.arange(round((t1 - t0) / sample) + 1)
    t, y, hits, rows = t0, np.zeros(4), [], [np.concatenate([[t0], np.zeros(4)])]
    while t < t1 - 1e-12:
        k = math.floor(t + 1e-12)
        end = min(k + 1, t1)
        inside = grid[(grid > t + 1e-12) & (grid <= end + 1e-12)]
        sol = solve_ivp(rhs, (t, end), y, args=(k,), events=gap, method="DOP853", rtol=1e-12, atol=1e-14,
                        dense_output=True)
        t_stop = sol.t_events[0][0] if sol.status == 1 else end
        for tg in inside[inside <= t_stop]:
            rows.append(np.concatenate([[tg], sol.sol(tg)]))
        if sol.status == 1:
            t, y = t_stop, sol.y_events[0][0].copy()
            rows.append(np.concatenate([[t], y]))          # both sides of the impact
            normal = y[:2] / np.linalg.norm(y[:2])
            y[2:] -= 2 * (y[2:] @ normal) * normal
            rows.append(np.concatenate([[t], y]))
            hits.append(t)
        else:
            t, y = end, sol.y[:, -1]
    return np.array(hits), np.array(rows)


if __name__ == "__main__":
    hits, rows = closed_loop()
    out = Path(__file__).with_suffix(".csv")
    np.savetxt(out, rows, delimiter=",", header="time,plant.x,plant.y,plant.vx,plant.vy", comments="", fmt="%.17g")
    print(f"wrote {out}: {len(rows)} samples; impacts at {np.array2string(hits, precision=9)}")
