"""drivers.feather: command line encode/decode, feedback lines (ours and the reference's)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from drivers.errors import DecodeError
from drivers.feather import (
    ZERO_COMMAND,
    decode_command,
    decode_feedback,
    encode_command,
    encode_feedback,
)


def test_command_format_matches_reference_examples():
    # notes §11.7.1: README example line and the stop line
    assert encode_command(0.5, 0.1) == b"0.500000,0.100000\n"
    assert ZERO_COMMAND == b"0.000000,0.000000\n"
    # notes §11.7.2: the reference writes "-0.000000"; we write a clean zero
    assert encode_command(-1e-7, -4e-7) == b"0.000000,0.000000\n"
    assert encode_command(-0.25, -0.65) == b"-0.250000,-0.650000\n"


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 33.0, "1"])
def test_command_refuses_nonfinite_and_oversize(bad):
    with pytest.raises(ValueError):
        encode_command(bad, 0.0)
    with pytest.raises(ValueError):
        encode_command(0.0, bad)


@given(st.floats(-32.767, 32.767), st.floats(-32.767, 32.767))
def test_command_round_trip_within_half_microunit(v, w):
    line = encode_command(v, w)
    assert line.endswith(b"\n") and line.count(b"\n") == 1 and len(line) <= 22
    v2, w2 = decode_command(line)
    assert abs(v2 - v) <= 5e-7 + 1e-12 and abs(w2 - w) <= 5e-7 + 1e-12


def test_decode_command_cases_from_notes():
    # notes §11.7.3
    assert decode_command("0.5,0.1") == (0.5, 0.1)
    assert decode_command(" 0.5,0.1 \r") == (0.5, 0.1)
    with pytest.raises(DecodeError, match="two comma-separated"):
        decode_command("0.5")
    with pytest.raises(DecodeError, match="two comma-separated"):
        decode_command("0.5,0.1,0")
    with pytest.raises(DecodeError, match="field w is not a number"):
        decode_command("0.5,abc")
    with pytest.raises(DecodeError, match="not finite"):
        decode_command("nan,0")


def test_feedback_ours_round_trip():
    line = encode_feedback("AUTO_ACTIVE", 0.5, -0.1)
    assert line == b"fb,AUTO_ACTIVE,0.500,-0.100\r\n"
    fb = decode_feedback(line, 12.5)
    assert (fb.t_s, fb.chassis_state, fb.v_mps, fb.w_radps) == (12.5, "AUTO_ACTIVE", 0.5, -0.1)
    assert encode_feedback("MANUAL_READY", -0.0001, 0.0) == b"fb,MANUAL_READY,0.000,0.000\r\n"


@given(st.sampled_from(["AUTO_ACTIVE", "MANUAL_READY", "ESTOPPED"]), st.floats(-30, 30), st.floats(-30, 30))
def test_feedback_round_trip_mm_resolution(state, v, w):
    fb = decode_feedback(encode_feedback(state, v, w), 0.0)
    assert fb.chassis_state == state
    assert abs(fb.v_mps - v) <= 5e-4 + 1e-9 and abs(fb.w_radps - w) <= 5e-4 + 1e-9


def test_feedback_reference_formats():
    # notes §11.7.5: D "5,0.5,0.1\r\n", S "0.5 0.1\r\n"
    d = decode_feedback(b"5,0.5,0.1\r\n", 1.0)
    assert (d.chassis_state, d.v_mps, d.w_radps) == ("AUTO_ACTIVE", 0.5, 0.1)
    assert decode_feedback("1,0.0,0.0", 1.0).chassis_state == "MANUAL_READY"
    assert decode_feedback("9,0.0,0.0", 1.0).chassis_state == "STATE_9"
    s = decode_feedback(b"0.5 0.1\r\n", 2.0)
    assert (s.chassis_state, s.v_mps, s.w_radps) == ("UNKNOWN", 0.5, 0.1)


def test_non_feedback_lines_are_skipped_and_bad_feedback_named():
    for line in ["", "log,serial command restored", "err,bad command", "Auto-reload is off.",
                 "Traceback (most recent call last):", "Bad twist '0.5': x"]:
        assert decode_feedback(line, 0.0) is None
    with pytest.raises(DecodeError, match="4 fields"):
        decode_feedback("fb,AUTO_ACTIVE,0.5", 0.0)
    with pytest.raises(DecodeError, match="field v is not a number"):
        decode_feedback("fb,AUTO_ACTIVE,x,0.5", 0.0)
    with pytest.raises(DecodeError, match="not finite"):
        decode_feedback("fb,AUTO_ACTIVE,0.5,inf", 0.0)


def test_feather_decoder_stream_split_errors_and_overlong():
    from drivers.feather import FeatherDecoder
    from drivers.streams import DecodeErrorRecord

    d = FeatherDecoder()
    assert d.feed(b"fb,AUTO_AC", 1.0) == []
    out = d.feed(b"TIVE,0.5,0.1\r\nlog,x\r\nfb,AUTO_ACTIVE,zz,0\r\n5,0.2,0.0\n", 2.0)
    assert [type(x).__name__ for x in out] == ["FeatherFeedback", "DecodeErrorRecord", "FeatherFeedback"]
    assert out[0].t_s == 2.0 and out[0].v_mps == 0.5 and out[2].chassis_state == "AUTO_ACTIVE"
    # offset of the bad line: "fb,AUTO_AC" (10) + "TIVE,0.5,0.1\r\n" (14) + "log,x\r\n" (7) = 31
    assert out[1].offset == 31 and "field v is not a number" in out[1].error
    # an overlong line is one error, and its tail is not decoded as a line of its own
    out = d.feed(b"x" * 100, 3.0) + d.feed(b"y" * 100 + b",5,0.1,0.1\n" + b"fb,ESTOPPED,0,0\n", 3.0)
    assert len(out) == 2 and isinstance(out[0], DecodeErrorRecord) and "longer than 128" in out[0].error
    assert out[1].chassis_state == "ESTOPPED"
    assert d.stats() == {"format": "feather", "bytes_in": d.bytes_in, "messages": 3, "errors": 2, "ignored": 1}


def test_feather_decoder_never_raises_on_garbage():
    import random

    from drivers.feather import FeatherDecoder

    rng = random.Random(7)
    d = FeatherDecoder()
    for _ in range(300):
        d.feed(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 80))), 0.0)
