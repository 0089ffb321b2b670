/* State of the nonsmooth kernel: the part of the FMU state that a mechanical plant evolves.
 * Included by the generated model_spec.h after the sizes NQ (coordinates) and NC (contacts). */
#ifndef COSIM_KERNEL_STATE_H
#define COSIM_KERNEL_STATE_H

#include "contract.h"   /* the event kinds and the outputs that report them */

#if NC > MAX_CONTACTS
#error "more contacts than the LCP solver and the contact masks take (MAX_CONTACTS of cosim/contract.py)"
#endif

typedef struct {
    double q[NQ], v[NQ];
    double h_try;            /* step size the integrator proposes next */
    int closed[NC];          /* contact held by the acceleration-level LCP */
    double t_close[NC];      /* end of a summed accumulation of impacts, INFINITY if none pending */
    int impacts;
    double t_event;          /* the last event */
    int step_events;         /* events in the last doStep, including any at its start */
    double t_step_start;
    double t_step_event;     /* first event after the start of the last doStep (if step_has_inner) */
    int step_has_inner;
    /* per kind (code - 1), the contacts (bit j) with such an event at the start of the last doStep,
     * at its first event instant after the start (t_step_event) and at its last one (t_event) */
    unsigned start_contacts[N_EVENT_KINDS], first_contacts[N_EVENT_KINDS], last_contacts[N_EVENT_KINDS];
    double v_pre[NQ];        /* velocities just before the last impact */
    double impulse[NC];      /* impulses of the last impact */
    double t_loop;           /* guard against a loop of events that makes no progress in time */
    int n_loop;
} MechState;

#define MODEL_STATE_TYPE MechState

#endif
