"""A serialized FMU state of another build, of the very same size, is refused by its GUID (FMI 2.0)
or instantiation token (FMI 3.0), both of which the build hashes from the spec, the sources and
the flags (cosim/build.py): plant_src/common/frame.c compares the one in the state's header with
its own.

The other build (conftest's other_ball_build) is the BouncingBall's model.toml with another
description: the same model name, variables and sizes, so its state has the same size and the
same layout, and from the same run the same bytes but for the token in the header. Its own FMU
takes it back and goes on as the product's FMU did; the product's BouncingBall refuses it with
fmiError and one sentence naming both tokens, and goes on after setting a state it saved before
(the FMI 2.0 and 3.0 texts on fmi2Error/fmi3Error), the very state the refused call was asked to
overwrite. The state refused into it is one of the other build taken later (at T_LATER, after
an impact): had the refused call written it there, the product's FMU would go on from there,
not from T_SAVED.
"""
import pytest
from fmpy.fmi1 import FMICallException

from cosim.build import ROOT, fmu_path
from cosim.fmu import FMU

FMI_ERROR = 3            # fmi2Error and fmi3Error
TOKEN_NAME = {2: "GUID", 3: "instantiationToken"}   # what each standard calls the build's identity
PARAMETERS = {"e": 0.8, "h0": 1.0}
T_SAVED, T_LATER, T_END, STEP = 0.3, 0.6, 1.5, 0.05   # the first impact at 0.45 s


def run(fmu, t0, t1):
    """(t, h, v) at every communication point from t0 to t1."""
    rows, t = [], t0
    while t < t1 - 1e-12:
        fmu.step(t, STEP)
        t += STEP
        rows.append((t, fmu.get("h"), fmu.get("v")))
    return rows


def deserialize(fmu, data, state):
    """The FMU's own deserialize call into `state`: the status it raised with, or None if it
    succeeded, and what it logged."""
    call = fmu.slave.deserializeFMUState if fmu.fmi3 else fmu.slave.deSerializeFMUstate
    seen = len(fmu.messages)
    try:
        call(data, state)
        return None, fmu.messages[seen:]
    except FMICallException as err:
        return err.status, fmu.messages[seen:]


@pytest.mark.parametrize("fmi", [2, 3])
def test_a_state_of_another_build_of_the_same_size_is_refused(fmus, other_ball_build, fmi):
    # FMI 3.0 without Event Mode and early return: every step goes through its impacts
    own = FMU(fmu_path(ROOT / "fmus", "BouncingBall", fmi), event_mode=False, early_return=False)
    other = FMU(other_ball_build[fmi], instance_name="other build", event_mode=False, early_return=False)
    fn = "fmi3DeserializeFMUState" if fmi == 3 else "fmi2DeSerializeFMUstate"
    try:
        own_token, other_token = own.md.guid, other.md.guid
        assert own.md.modelName == other.md.modelName and own_token != other_token
        for fmu in (own, other):
            fmu.initialize(parameters=PARAMETERS)
            run(fmu, 0.0, T_SAVED)
        saved, other_saved = own.get_state(), other.get_state()
        own_data, other_data = own.serialize(saved), other.serialize(other_saved)
        # the same size, and the same bytes but for the token in the header
        assert len(other_data) == len(own_data)
        assert own_token.encode() in own_data and other_token.encode() in other_data
        assert other_data.replace(other_token.encode(), own_token.encode()) == own_data
        reference = run(own, T_SAVED, T_END)
        assert sum(1 for a, b in zip(reference, reference[1:]) if b[2] > a[2]) >= 2   # impacts in it
        # the other build's state later on, after the first impact
        assert run(other, T_SAVED, T_LATER) == reference[:round((T_LATER - T_SAVED) / STEP)]
        later = other.get_state()
        later_data = other.serialize(later)
        # its own build takes the state at T_SAVED back, into the one it saved at T_LATER, and goes
        # on from T_SAVED as the product's FMU did
        assert deserialize(other, other_data, later[0]) == (None, [])
        other.set_state((later[0], T_SAVED))
        assert run(other, T_SAVED, T_END) == reference
        # the product's FMU refuses the later one, into the state it saved at T_SAVED
        status, said = deserialize(own, later_data, saved[0])
        assert status == FMI_ERROR, status
        assert len(said) == 1 and said[0] == (f"{fn}: the serialized state belongs to another FMU "
                                              f"({TOKEN_NAME[fmi]} {other_token}, expected {own_token})"), said
        # and goes on from the state it saved before, untouched by the refused call
        own.set_state(saved)
        assert run(own, T_SAVED, T_END) == reference
        # its own serialized state it takes
        taken = own.deserialize(own_data, T_SAVED)
        own.set_state(taken)
        assert run(own, T_SAVED, T_END) == reference
        for fmu, state in ((own, saved), (own, taken), (other, other_saved), (other, later)):
            fmu.free_state(state)
        print(f"\nFMI {fmi}: {said[0]}")
    finally:
        own.close()
        other.close()
