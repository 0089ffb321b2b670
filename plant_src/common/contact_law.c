/* The impact law of a contact: Newton's kinematic restitution in Moreau's form, for a rigid
 * contact (Bourgeot & Brogliato, "Tracking control of complementarity Lagrangian systems",
 * IJBC 2005, eq. 4; Brogliato, "Nonsmooth Mechanics", 3rd ed., Springer 2016, Sec. 4.3):
 *     0 <= P_j  _|_  W_j v+ + e_j W_j v- >= 0.
 *
 * This file is the seam of the contact law. The rest of the kernel asks a contact for its
 * restitution and for the time left to an accumulation of its impacts, and nothing else, so that a
 * compliant law (Kelvin-Voigt, Hunt-Crossley, Lankarani-Nikravesh: a force in F while the gap is
 * negative, no impulse) or a frictional one can sit beside it without touching the integrator or
 * the event location. */
#include "kernel.h"

double law_restitution(const FmuState *s, int j) { return PAR(s, IDX_E[j]); }

/* The bounces left after an impact at w_plus under a constant acceleration acc < 0 take
 * 2 w_plus e^k / |acc| each, k = 0, 1, ...: their sum is 2 w_plus / (|acc| (1 - e)). They are
 * summed once the next one rises w_plus^2 / (2 |acc|) < zeno_gap, below resolution. */
double law_accumulation_tail(const FmuState *s, double w_plus, double acc, double e) {
    if (!(w_plus * w_plus / (2.0 * -acc) < PAR(s, R_ZENO_GAP))) return -1.0;
    return 2.0 * w_plus / (-acc * (1.0 - e));
}
