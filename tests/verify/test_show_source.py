"""bench_timing.show_source, the crowded generator: its default text is pinned, its pace changes only speeds and waits."""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

from bench_timing import show_source

#: sha256 of show_source's text at dd8d98f, before it took a pace: the shows of the issue's table.
PINNED = {
    (8, 200, 1, 25): "0e7cec408f3b03c8b687f8eb53240a89633c52876a8f9e242587a09378caf24b",
    (3, 24, 2, 25): "98231c196a8e31ecfa6da54e35b975a96b9769f1b183a457c58afa5d6c9158cf",
    (32, 50, 7, 10): "6270ed8e65490bc9634649b520e595dee21d72dc19c714b047ee667dc02af7e1",
    (8, 3200, 1, 25): "af1b4bbbcd55c765f2bca1d551478bd70b61b000ee38370872d1b2871a815d38",
}


@pytest.mark.parametrize("args", sorted(PINNED))
def test_the_default_text_is_as_before(args: tuple[int, int, int, int]) -> None:
    for text in (show_source(*args), show_source(*args, pace=1.0)):
        assert hashlib.sha256(text.encode()).hexdigest() == PINNED[args]


def test_a_pace_changes_only_the_speed_settings_and_the_waits() -> None:
    plain, paced = show_source(4, 80, 3).splitlines(), show_source(4, 80, 3, pace=1.5).splitlines()
    speed = [line for line in paced if line.startswith(("maxSpeed(", "acceleration(", "deceleration("))]
    assert len(speed) == 3
    rest = [line for line in paced if line not in speed]
    assert len(rest) == len(plain)
    for a, b in zip(plain, rest, strict=True):
        if a.startswith("wait("):
            assert b.startswith("wait(") and float(b.split(", ")[1][:-1]) < float(a.split(", ")[1][:-1]) + 1e-9
        else:
            assert a == b
    with pytest.raises(ValueError, match="pace"):
        show_source(2, 10, pace=0.5)
