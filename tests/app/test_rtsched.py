"""app.runtime.rtsched: SCHED_FIFO for the calling thread only, refused cleanly without the right."""

from __future__ import annotations

import os
import threading

import pytest

from app.runtime import rtsched


def _in_thread(fn):
    out = {}

    def body():
        out["answer"] = fn()
        out["policy"] = os.sched_getscheduler(0)
        out["priority"] = os.sched_getparam(0).sched_priority

    th = threading.Thread(target=body)
    th.start()
    th.join(5)
    return out


def test_zero_leaves_ordinary_scheduling():
    out = _in_thread(lambda: rtsched.make_realtime(0, "test"))
    assert out == {"answer": "SCHED_OTHER", "policy": os.SCHED_OTHER, "priority": 0}


def test_fifo_applies_to_the_calling_thread_only():
    try:  # can this process get SCHED_FIFO at all? (root or CAP_SYS_NICE or an rtprio limit)
        probe = _in_thread(lambda: os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(3)))
    except PermissionError:
        probe = None
    if probe is None or probe["policy"] != os.SCHED_FIFO:
        pytest.skip("this machine refuses SCHED_FIFO; the refusal path is tested below")
    before = os.sched_getscheduler(0)
    out = _in_thread(lambda: rtsched.make_realtime(7, "test"))
    assert out == {"answer": "SCHED_FIFO:7", "policy": os.SCHED_FIFO, "priority": 7}
    assert os.sched_getscheduler(0) == before  # the caller's own thread (the test's) is untouched


@pytest.mark.parametrize("exc, shown", [
    (PermissionError(1, "Operation not permitted"), "SCHED_OTHER (not permitted)"),
    (OSError(22, "Invalid argument"), "SCHED_OTHER (Invalid argument)"),
])
def test_a_refusal_keeps_ordinary_scheduling_and_says_why(monkeypatch, caplog, exc, shown):
    def refuse(*_a):
        raise exc

    monkeypatch.setattr(rtsched.os, "sched_setscheduler", refuse)
    out = _in_thread(lambda: rtsched.make_realtime(10, "control loop"))
    assert out["answer"] == shown
    assert out["policy"] == os.SCHED_OTHER
    assert "control loop: SCHED_FIFO 10" in caplog.text
