"""The temporal network: event bounds, exact overlap questions, barriers' max semantics."""

from __future__ import annotations

import pytest

from ccr.verify.stn import Step, TimingNetwork


def _crossing(drift: float) -> TimingNetwork:
    # A occupies the crossing from 20 s to 21 s; B from 22.5 s: 1.5 s apart after 20 s.
    return TimingNetwork(
        {"A": [Step(20.0), Step(1.0)], "B": [Step(22.5), Step(1.0)]}, {}, drift
    )


def test_crossing_gap_closes_at_five_percent_not_one() -> None:
    assert _crossing(0.05).can_overlap("A", (1, 2), "B", (1, 2)) is not None
    assert _crossing(0.01).can_overlap("A", (1, 2), "B", (1, 2)) is None
    # Closed form: 21(1+e) > 22.5(1-e)  <=>  e > 1.5 / 43.5.
    e = 1.5 / 43.5
    assert _crossing(e + 1e-4).can_overlap("A", (1, 2), "B", (1, 2)) is not None
    assert _crossing(e - 1e-4).can_overlap("A", (1, 2), "B", (1, 2)) is None


def test_witness_is_admissible() -> None:
    w = _crossing(0.05).can_overlap("A", (1, 2), "B", (1, 2))
    assert w is not None
    t = w.times
    assert 20 * 0.95 - 1e-9 <= t[("A", 1)] <= 20 * 1.05 + 1e-9
    assert t[("A", 1)] < t[("B", 2)] and t[("B", 1)] < t[("A", 2)]


def test_barrier_before_crossing_rules_it_out() -> None:
    chains = {
        "A": [Step(18.0), Step(barrier=0), Step(2.0), Step(1.0)],
        "B": [Step(18.0), Step(barrier=0), Step(3.5), Step(1.0)],
    }
    net = TimingNetwork(chains, {0: ("A", "B")}, 0.05)
    assert net.can_overlap("A", (3, 4), "B", (3, 4)) is None


def test_chain_of_barriers_latest_release_by_hand() -> None:
    # b0 = max(A 10, B 12); b1 = max(b0 + A 5, C 30); b2 = max(b1 + C 1, B(b0) 20).
    chains = {
        "A": [Step(10.0), Step(barrier=0), Step(5.0), Step(barrier=1)],
        "B": [Step(12.0), Step(barrier=0), Step(20.0), Step(barrier=2)],
        "C": [Step(30.0), Step(barrier=1), Step(1.0), Step(barrier=2)],
    }
    net = TimingNetwork(chains, {0: ("A", "B"), 1: ("A", "C"), 2: ("B", "C")}, 0.1)
    assert net.nominal.release == {0: 12.0, 1: 30.0, 2: 32.0}
    assert net.latest.release[0] == pytest.approx(13.2)
    assert net.latest.release[1] == pytest.approx(33.0)
    assert net.latest.release[2] == pytest.approx(max(33.0 + 1.1, 13.2 + 22.0))
    assert net.earliest.release[2] == pytest.approx(max(27.0 + 0.9, 10.8 + 18.0))
    # Longest wait of A at b1: C at its latest (33) minus A at its earliest (max(9, 10.8) + 4.5).
    assert net.max_wait(1, "A") == pytest.approx(33.0 - 15.3)
    assert net.max_wait(1, "C") == pytest.approx(0.0)


def test_max_semantics_is_not_the_relaxation() -> None:
    # The release of b cannot be later than its latest arrival, although r >= a_i alone allows it.
    chains = {
        "A": [Step(1.0), Step(barrier=0), Step(1.0)],
        "B": [Step(1.0), Step(barrier=0), Step(5.0)],
        "C": [Step(10.0)],
    }
    net = TimingNetwork(chains, {0: ("A", "B")}, 0.0)
    # A runs from 1 to 2 after the barrier; C never reaches 10 before then.
    assert net.can_overlap("A", (2, 3), "C", (1, None)) is None
    assert net.can_overlap("A", (3, None), "C", (1, None)) is not None


def test_deadlock_is_rejected() -> None:
    with pytest.raises(ValueError, match="deadlock"):
        TimingNetwork(
            {"A": [Step(barrier=0), Step(barrier=1)], "B": [Step(barrier=1), Step(barrier=0)]},
            {0: ("A", "B"), 1: ("A", "B")},
        )
