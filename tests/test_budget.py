"""dynsys._budget: the wall-clock deadline every long computation polls (issue 21)."""

from __future__ import annotations

import math
import pickle
import time

import pytest

from dynsys._budget import UNLIMITED, Budget, as_budget
from dynsys._validate import ParameterError


def test_expires_after_its_seconds_and_not_before():
    b = Budget(0.2)
    assert b.limited and not b.expired()
    assert 0.0 < b.remaining() <= 0.2
    time.sleep(0.25)
    assert b.expired() and b.remaining() == 0.0
    assert b.elapsed() >= 0.25


def test_started_in_the_past_counts():
    b = Budget(1.0, started=time.monotonic() - 2.0)  # the command line's start instant
    assert b.expired()


@pytest.mark.parametrize("bad", [0, -1.0, math.nan, "2", True, None.__class__])
def test_bad_values_name_the_argument(bad):
    with pytest.raises(ParameterError) as e:
        Budget(bad, argument="--max-seconds")
    assert e.value.argument == "--max-seconds"


def test_none_and_inf_are_no_limit():
    assert as_budget(None) is UNLIMITED and not UNLIMITED.limited and not UNLIMITED.expired()
    inf = as_budget(math.inf)
    assert not inf.limited and inf.remaining() == math.inf
    b = Budget(5)
    assert as_budget(b) is b  # a shared deadline is passed on as it is


def test_pickle_carries_the_remaining_seconds():
    b = Budget(0.5, argument="--max-seconds")
    time.sleep(0.2)
    c = pickle.loads(pickle.dumps(b))
    assert c.argument == "--max-seconds" and c.max_seconds == 0.5
    assert c.remaining() <= b.remaining() + 0.01  # not a fresh 0.5 s
    assert c.remaining() < 0.35
    time.sleep(c.remaining() + 0.01)
    assert c.expired()
    assert not pickle.loads(pickle.dumps(UNLIMITED)).limited


def test_within_takes_the_earlier_deadline():
    outer = Budget(100.0, argument="--max-seconds")
    inner = outer.within(0.05, argument="max_seconds")
    assert inner.argument == "max_seconds" and inner.deadline < outer.deadline
    assert outer.within(1000.0) is outer


def test_loop_ends_by_iterations_or_by_time():
    lp = UNLIMITED.loop(5)
    assert list(lp) == [0, 1, 2, 3, 4] and lp.exhausted and lp.count == 5
    b = Budget(0.1)
    lp = b.loop(10**9)
    for _ in lp:
        time.sleep(0.01)
    assert lp.expired and 5 <= lp.count < 20
    lp = Budget(10.0).loop(10)
    for i in lp:
        break
    assert lp.ended_by == ""  # left by the body


def test_message_names_the_argument_and_what_was_kept():
    b = Budget(2, argument="--max-seconds")
    m = b.message("14 of 94 chunks kept")
    assert m == "wall-clock budget reached: --max-seconds=2 s; 14 of 94 chunks kept"
