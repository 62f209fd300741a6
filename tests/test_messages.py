"""The message module is the contract between processes: round trips, tags, keys."""

import math

import msgspec
import pytest
from hypothesis import given
from hypothesis import strategies as st

from common.messages import (
    TYPE_BY_TOPIC,
    ApprovedCommand,
    Intention,
    Keys,
    MotionCommand,
    RobotState,
    Wrench,
    decode,
    decode_any,
    decode_or_none,
    encode,
)

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
vec6 = st.tuples(finite, finite, finite, finite, finite, finite)


@given(seq=st.integers(1, 2**63 - 1), ipoc=st.integers(0, 2**63 - 1), pose=vec6)
def test_robot_state_round_trip(seq: int, ipoc: int, pose: tuple) -> None:
    msg = RobotState(seq=seq, stamp_ns=1, ipoc=ipoc, pose=pose)
    assert decode(encode(msg), RobotState) == msg
    assert decode_any(encode(msg)) == msg


def test_tag_selects_type_and_wrong_type_is_refused() -> None:
    cmd = MotionCommand(seq=1, stamp_ns=2, ipoc=3, delta=(0.0,) * 6, velocity=(0.0,) * 6,
                        intention=(Intention.STOPPING,) * 6)
    data = encode(cmd)
    assert isinstance(decode_any(data), MotionCommand)
    with pytest.raises(msgspec.ValidationError):
        decode(data, ApprovedCommand)


def test_decode_or_none_gives_the_message_or_none_for_a_wrong_type_or_garbage() -> None:
    state = RobotState(seq=1, stamp_ns=2, ipoc=3, pose=(0.0,) * 6)
    assert decode_or_none(encode(state), RobotState) == state
    assert decode_or_none(encode(state), ApprovedCommand) is None  # another type's tag
    assert decode_or_none(b"\xc1 not msgpack", RobotState) is None


def test_wrong_length_vector_is_refused() -> None:
    bad = msgspec.msgpack.encode({"type": "approved_command", "seq": 1, "stamp_ns": 1, "ipoc": 1,
                                  "delta": [0.0] * 5})
    with pytest.raises(msgspec.ValidationError):
        decode(bad, ApprovedCommand)


def test_nan_survives_encoding_so_consumers_must_check() -> None:
    # MessagePack carries NaN faithfully; the supervisor and robot_gw must refuse it themselves.
    w = Wrench(seq=1, stamp_ns=1, force=(math.nan, 0.0, 0.0), torque=(0.0, 0.0, 0.0), valid=True)
    assert math.isnan(decode(encode(w), Wrench).force[0])


def test_keys_are_under_the_cell_prefix() -> None:
    k = Keys("cellA")
    assert k.approved == "hrc/cellA/safety/approved"
    assert k.alive("robot_gw") == "hrc/cellA/alive/robot_gw"
    for topic in TYPE_BY_TOPIC:
        assert f"{k.prefix}/{topic}".startswith("hrc/cellA/")


@pytest.mark.parametrize("bad", ["", "a/b", "a*", "$x", " c"])
def test_bad_cell_names_are_refused(bad: str) -> None:
    with pytest.raises(ValueError):
        Keys(bad)
