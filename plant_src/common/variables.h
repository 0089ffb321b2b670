/* The variable table's services that the FMI frame (frame.c) and a plant's mechanics library
 * (mechanics_lib.c) share, so that both refuse the same values with the same sentence: the look-up
 * of a variable by name and the validation of parameter and input values against the spec's
 * ranges. The sentences themselves go through message_set and message_append (model.h), which
 * variables.c defines for both. Hidden in the source, as the kernel's functions are (kernel.h),
 * so that a rebuild by another tool (fmpy compile) exports nothing more than ours. */
#ifndef COSIM_VARIABLES_H
#define COSIM_VARIABLES_H

#include "model.h"

#if defined(__GNUC__) || defined(__clang__)
#define VARIABLES_INTERNAL __attribute__((visibility("hidden")))
#else
#define VARIABLES_INTERNAL
#endif

/* the variable of the spec called `name`, NULL if there is none */
VARIABLES_INTERNAL const VarInfo *variable_named(const char *name);

/* Every parameter and input of s within the spec's ranges (a Real finite, > 0 where positive, in
 * [min, max] where given; an Integer in its [min, max]): 1, or 0 with a sentence naming the first
 * one that is not. The frame runs it at fmi2ExitInitializationMode, the mechanics library in
 * mech_check. */
VARIABLES_INTERNAL int validate_ranges(const FmuState *s, Message *err);

#endif
