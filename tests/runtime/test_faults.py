"""FaultBook: which faults hold, which are events, and what clears each."""

import pytest

from xr1_policy_node.runtime.faults import EVENT_SHOW_S, MODEL_FAULTS, FaultBook


def test_model_faults_hold_until_cleared_and_clearing_reports_them():
    book = FaultBook()
    book.latch("model_nan", "policy returned non-finite actions")
    book.latch("ik_error", "unreachable")
    assert book.holding and sorted(book.latched()) == ["ik_error", "model_nan"]
    assert sorted(book.clear_model_faults()) == ["ik_error", "model_nan"]
    assert not book.holding and book.clear_model_faults() == []
    # The detail stays for the status' fault_details after the fault cleared.
    assert book.details()["model_nan"] == "policy returned non-finite actions"


def test_worker_faults_follow_the_worker_and_survive_a_model_reset():
    book = FaultBook()
    book.follow_worker("worker_dead", "exit code -9")
    book.latch("model_error", "boom")
    assert book.clear_model_faults() == ["model_error"]
    assert book.latched() == ["worker_dead"]  # a reset cannot revive a dead worker
    book.follow_worker("inference_timeout", "no result after 5 s")
    assert book.latched() == ["inference_timeout"]  # replaced, not accumulated
    book.follow_worker("", "")
    assert not book.holding
    with pytest.raises(ValueError, match="worker fault"):
        book.latch("worker_dead", "set by follow_worker only")


def test_events_never_hold_and_expire():
    book = FaultBook()
    book.event("bad_image:ego", "encoding bgr16", now=10.0)
    assert not book.holding
    assert book.events(10.0 + EVENT_SHOW_S) == ["bad_image:ego"]
    assert book.events(10.0 + EVENT_SHOW_S + 0.01) == []
    book.event("time_jump", "clock went back", now=50.0)
    book.forget_events()
    assert book.events(50.0) == []


def test_every_model_fault_code_is_cleared_by_a_new_try():
    book = FaultBook()
    for code in MODEL_FAULTS:
        book.latch(code, "x")
    assert sorted(book.clear_model_faults()) == sorted(MODEL_FAULTS) and not book.holding
