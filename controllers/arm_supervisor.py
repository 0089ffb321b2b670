"""The supervisor of bourgeot-brogliato-2005 Fig. 8 for one cycle's way down: free motion, the
transition phase I_k that hits the ground on purpose, and the constrained phase, around the PD+
law of eq. (18) (controllers/arm_pdplus.py), and the take-off of Sec. 3.3-3.4. The cyclic task
(several cycles, V(tau_0^k) per cycle) is not here yet.

Phases (output `phase`) and what switches them:
  0 free (U_nc on the circle) until the time event tau_0;
  1 transition before the first impact: at tau_0, V(tau_0) of eq. (17) is taken, q_2d* = x_d(tau_0)
    is frozen, and q_1d* follows the cubic (A.5) from y_d(tau_0) down to -alpha V(tau_0),
        q_1d*(s) = y_d(tau_0) - [y_d(tau_0) + alpha V(tau_0)] (3 s^2 - 2 s^3),  s = (t - tau_0)/delta,
    reached with zero slope at tau_1 = tau_0 + delta and held;
  2 transition after the first impact t_0 (the plant's event): eq. (19), q_d = (0, q_2d*) for V and
    q_d* = (-alpha V(tau_0), q_2d*) for the law, a virtual potential force that presses on the
    ground; the impacts accumulate and the plant reports the end t_inf ("contact closed");
  3 constrained from t_f = max(t_inf, tau_0 + Delta): U_c with q_d = q_d* = (0, x_d(t)) and the
    desired force lambda_d; from the time event t_takeoff, lambda_d(t) decreases at `ramp` N/s,
    past zero if need be (Fig. 7), until the plant's contact LCP lets go ("detachment"): by
    Claim 4 (eqs. 25-26) that is when b = D M^-1 [-F + U_nc - D^T (1 + K_f) lambda_d] turns
    positive (output `b`, from the block's own model);
  4 free after take-off t_d: q_1d rises as the cubic lift (3 s^2 - 2 s^3), s = (t - t_d)/T, x_d
    frozen, with T chosen so that its initial acceleration 6 lift/T^2 satisfies (31),
    q_1d''(t_d+) >= max(0, -[M^-1]_11 (1 + K_f) lambda_d(t_d-)).
The times of each switch are kept in `log` [(phase, t)] and output (`t_first_impact`, `t_inf`).
"""
import math

import numpy as np

from arm_pdplus import ArmPDPlus


class ArmSupervisor(ArmPDPlus):
    outputs = ArmPDPlus.outputs + ("phase", "V_tau0", "t_first_impact", "t_inf", "y_star", "lambda_d_now", "b",
                                   "t_d")
    parameters = {**ArmPDPlus.parameters, "tau0": 4.0, "delta": 0.4, "Delta": 1.0, "alpha": 100.0,
                  "t_takeoff": math.inf, "ramp": 20.0, "lift": 0.1, "start_phase": 0.0}
    units = {**ArmPDPlus.units, "phase": "1", "V_tau0": "J", "t_first_impact": "s", "t_inf": "s", "y_star": "m", "lambda_d_now": "N", "b": "m/s2", "t_d": "s",
             "t_takeoff": "s", "ramp": "N/s", "lift": "m", "start_phase": "1", "tau0": "s",
             "delta": "s", "Delta": "s", "alpha": "m/J"}

    def start(self, t):
        if not (self.delta > 0 and self.Delta > 0 and self.alpha >= 0):
            raise ValueError(f"ArmSupervisor: delta = {self.delta}, Delta = {self.Delta} must be > 0 and "
                             f"alpha = {self.alpha} >= 0")
        if self.start_phase not in (0.0, 3.0):
            raise ValueError(f"ArmSupervisor: start_phase = {self.start_phase}: 0 (free) or 3 (on the ground)")
        self.constrained = 1.0 if self.start_phase == 3.0 else 0.0
        super().start(t)
        self.phase, self.log = int(self.start_phase), [(int(self.start_phase), t)]
        self.V0 = self.y0 = self.x_star = math.nan
        self.t0 = self.t_inf = self.t_f = self.t_d = math.nan
        self.lift_T = math.nan

    def desired_force(self, t):
        return self.lambda_d - self.ramp * max(0.0, t - self.t_takeoff)

    def _switch(self, phase, t):
        self.phase = phase
        self.log.append((phase, t))

    def targets(self, t):
        if self.phase == 0 or self.phase == 3:
            return super().targets(t)
        zero = np.zeros(2)
        if self.phase == 4:
            s = min((t - self.t_d) / self.lift_T, 1.0)
            T, h = self.lift_T, self.lift
            y = h * (3 * s * s - 2 * s ** 3)
            dy, ddy = (h * (6 * s - 6 * s * s) / T, h * (6 - 12 * s) / T ** 2) if s < 1.0 else (0.0, 0.0)
            d = (np.array([y, self.x_star]), np.array([dy, 0.0]), np.array([ddy, 0.0]))
            return d, d
        bottom = -self.alpha * self.V0
        if self.phase == 1:
            s = min(max((t - self.tau0) / self.delta, 0.0), 1.0)
            span = self.y0 - bottom
            inside = 0.0 < s < 1.0
            y = self.y0 - span * (3 * s * s - 2 * s ** 3)
            dy = -span * (6 * s - 6 * s * s) / self.delta if inside else 0.0
            ddy = -span * (6 - 12 * s) / self.delta ** 2 if inside else 0.0
            d = (np.array([y, self.x_star]), np.array([dy, 0.0]), np.array([ddy, 0.0]))
            return d, d
        return ((np.array([0.0, self.x_star]), zero, zero), (np.array([bottom, self.x_star]), zero, zero))

    def next_event(self, t):
        later = [x for x in (self.tau0 if self.phase == 0 else math.nan,
                             self.tau0 + self.delta if self.phase == 1 else math.nan,
                             self.t_f if self.phase == 2 else math.nan,
                             self.t_takeoff if self.phase == 3 else math.nan) if x > t]
        return min(later) if later else math.inf

    def event(self, t, events, u):
        kinds = {kind for _, kind in events}
        if self.phase == 0 and t >= self.tau0:
            self.V0 = self.lyapunov(t, u)
            (qd_, _, _), _ = super().targets(t)
            self.y0, self.x_star = qd_
            self._switch(1, t)
        if self.phase == 1 and "impact" in kinds:
            self.t0 = t
            self._switch(2, t)
        if self.phase == 2 and "contact closed" in kinds and math.isnan(self.t_inf):
            self.t_inf = t
            self.t_f = max(t, self.tau0 + self.Delta)
        if self.phase == 2 and t >= self.t_f:
            self.constrained = 1.0
            self._switch(3, t)
        if self.phase == 3 and "detachment" in kinds:
            self.t_d = t
            q, _, Mt, *_ = self.task(u)
            need = max(0.0, -np.linalg.inv(Mt)[0, 0] * (1 + self.K_f) * self.desired_force(t))
            self.lift_T = min(1.0, math.sqrt(6 * self.lift / need)) if need > 0 else 1.0
            self.x_star = q[1]
            self.constrained = 0.0
            self._switch(4, t)

    def claim4_b(self, t, law):
        """b of Claim 4 (eq. 25), D M^-1 [-F + U_nc - D^T (1 + K_f) lambda_d]: the contact
        acceleration the LCP would give with lambda = 0, from the law's evaluation at t."""
        Minv = np.linalg.inv(law["Mt"])
        free = Minv @ (law["U_nc"] - law["Ct"] @ law["v"] - law["gt"])
        return float(free[0] - Minv[0, 0] * (1 + self.K_f) * self.desired_force(t))

    def more_outputs(self, t, law):
        on_ground = self.phase == 3
        return {"phase": float(self.phase), "V_tau0": self.V0, "t_first_impact": self.t0, "t_inf": self.t_inf,
                "y_star": law["q_star"][0], "lambda_d_now": self.desired_force(t) if on_ground else 0.0,
                "b": self.claim4_b(t, law) if on_ground else math.nan, "t_d": self.t_d}
