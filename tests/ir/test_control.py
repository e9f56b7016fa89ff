"""Control strings: normalisation, validation and their interpretation as data."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from ccr.ir import (
    UNSHAPED,
    ControlPlan,
    normalize_control,
    parse_control,
)

control_text = st.text(alphabet="+-_!=x. ", min_size=1, max_size=30)


def test_single_bang_and_equals_expand() -> None:
    assert normalize_control("!") == "!!"
    assert normalize_control("=") == "=="
    assert normalize_control("++--") == "++--"


@pytest.mark.parametrize("bad", ["", "+\n-", "\t"])
def test_bad_strings_raise_with_a_sentence(bad: str) -> None:
    with pytest.raises(ValueError, match="control string"):
        normalize_control(bad)


def test_non_text_is_rejected() -> None:
    with pytest.raises(ValueError, match="must be text"):
        normalize_control(3)


def test_reference_examples() -> None:
    plan = parse_control("++__++____----")
    assert plan.start == "normal" and plan.end == "normal"
    assert plan.levels == (1, 2, 2, 2, 3, 4, 4, 4, 4, 4, 3, 2, 1, 0)
    jumps = parse_control("!!!!!!!!!!")
    assert jumps.start == "hard" and jumps.end == "hard"
    assert jumps.intervals == ("hold",) + ("jump",) * 8 + ("hold",)
    flee = parse_control("+++++!")
    assert flee.end == "hard" and flee.levels[-1] == 5
    chain = parse_control("=")
    assert chain.start == "carry" and chain.end == "handover" and chain.shapeless
    assert parse_control("=").start == "carry" and parse_control("=").end == "handover"
    assert parse_control("+=").start == "normal" and parse_control("+=").end == "handover"


def test_unshaped() -> None:
    assert parse_control(None) is UNSHAPED
    assert UNSHAPED.shapeless and UNSHAPED.intervals == ()


@given(control_text)
def test_one_interval_per_character(text: str) -> None:
    plan = parse_control(text)
    assert len(plan.intervals) == len(normalize_control(text))
    assert plan.levels[-1] == text.count("+") - text.count("-")


@given(control_text, st.lists(st.floats(0.01, 10.0), min_size=1, max_size=4))
def test_split_keeps_every_character_in_order(text: str, lengths: list[float]) -> None:
    plan = parse_control(text)
    parts = plan.split(lengths)
    assert len(parts) == len(lengths)
    assert sum((p.intervals for p in parts), ()) == plan.intervals
    assert parts[0].start == plan.start and parts[-1].end == plan.end
    if len(parts) > 1:
        assert all(p.start == "normal" for p in parts[1:])
        assert all(p.end == "normal" for p in parts[:-1])


def test_split_is_proportional() -> None:
    plan = parse_control("++++--")
    parts = plan.split([1.0, 2.0])
    assert [len(p.intervals) for p in parts] == [2, 4]
    assert isinstance(parts[0], ControlPlan)
