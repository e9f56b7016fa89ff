"""Control strings: parsing, normalisation and their meaning as data.

A control string such as ``"++__++____----"`` shapes the speed of one move.  This module only
decides *what* a string asks for (see ``docs/control-strings.md`` for the full interpretation
with plots); :mod:`ccr.optimize.profiles` turns that into a speed profile within the robot's
physical limits.

The interpretation in brief:

* A string of n characters divides the *whole* move into n intervals of equal time, the start
  ramp (from standstill, or from the previous move's speed) and the end ramp (to standstill, or
  to the hand-over speed) included: the start ramp lies at the beginning of the first interval,
  the end ramp at the end of the last, and each character acts in what the ramps leave of its
  interval.  So the same string looks the same on a short and on a long move.  Where a ramp
  covers whole intervals (a long string on a short move), their change of level is made in the
  first (last) interval the ramp leaves uncovered.
* The speed moves over a ladder of levels, each :data:`SPEED_STEP` times faster than the one
  below.  A ``+`` climbs one level during its interval (smoothly, over what is left of it), a
  ``-`` descends one level, every other character holds.  ``maxSpeed`` is a maximum: the
  string's highest level drives at the move's ``maxSpeed`` and every other level below it
  (:meth:`ControlPlan.speeds`), so ``"++++"`` at ``maxSpeed(0.1)`` climbs from 0.041 to
  0.1 m/s.  A move without a string cruises at ``maxSpeed``.  Where the path allows less than a
  level (a tight circle) the level is clamped there, with a ``limit`` warning.
* A leading ``!`` makes the start ramp use the physical maximum acceleration; a trailing ``!``
  makes the end ramp brake as hard as the robot can, as late as possible.  An inner ``!`` brakes
  to a standstill as hard as possible in the middle of its interval and starts again at once,
  back to the level it had (a "jump").
* A leading ``=`` starts at the previous move's final speed (the start ramp goes from there to
  the first level); a trailing ``=`` hands the speed over to the next move instead of stopping.
  Both ends of a hand-over must say ``=``; otherwise the ``=`` is ignored and the move starts or
  stops normally.
* Apart from these roles the first and last characters are ordinary intervals (they hold).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

#: Speed ratio between neighbouring levels: each ``+`` makes the robot 25 % faster, each ``-``
#: divides its speed by 1.25.  A ratio (rather than a fixed step in m/s) means that ``"++--"``
#: returns exactly to the speed it started at, the speed never reaches zero however many ``-``
#: follow, and a string reads the same whatever the move's ``maxSpeed``.
SPEED_STEP = 1.25

StartMode = Literal["normal", "hard", "carry"]
EndMode = Literal["normal", "hard", "handover"]
IntervalKind = Literal["rise", "fall", "hold", "jump"]

_KIND_OF: dict[str, IntervalKind] = {"+": "rise", "-": "fall"}


def normalize_control(raw: object) -> str:
    """The normalised form of a control string, or ``ValueError`` with a sentence saying why not.

    ``"!"`` becomes ``"!!"`` and ``"="`` becomes ``"=="``, as the reference prescribes; every
    other string is returned unchanged.  Any printable character is allowed (all but ``+ - ! =``
    mean "hold").
    """
    if not isinstance(raw, str):
        raise ValueError(f'a control string must be text such as "++__--", not {type(raw).__name__} {raw!r}')
    if raw == "":
        raise ValueError('a control string needs at least one character, e.g. "++__--"; leave it out for a normal move')
    bad = [c for c in raw if not c.isprintable()]
    if bad:
        raise ValueError(
            f"control string {raw!r} contains the unprintable character {bad[0]!r}; use only "
            "visible characters such as + - ! = _"
        )
    if raw in ("!", "="):
        return raw * 2
    return raw


@dataclass(frozen=True, slots=True)
class ControlPlan:
    """What a (normalised) control string asks for, as data.

    ``intervals`` has one kind per character; ``levels[i]`` is the speed level at the end of
    interval i (the level before the first interval is :attr:`first_level`, 0 for a whole
    string); :meth:`speeds` turns levels into m/s.  An unshaped move (no string) has no
    intervals and normal start and end.
    """

    text: str | None
    start: StartMode
    end: EndMode
    intervals: tuple[IntervalKind, ...]
    #: The level before the first interval: 0 for a whole string; for a share of one (a gear
    #: phase, see :meth:`split`) where that share starts on the whole string's ladder.
    first_level: int = 0
    #: The whole string's highest level, for a share of one (``None``: this string's own).
    peak_level: int | None = None

    @property
    def levels(self) -> tuple[int, ...]:
        """The level after each interval (the level before the first is :attr:`first_level`)."""
        out: list[int] = []
        level = self.first_level
        for kind in self.intervals:
            level += 1 if kind == "rise" else -1 if kind == "fall" else 0
            out.append(level)
        return tuple(out)

    @property
    def ladder(self) -> tuple[int, ...]:
        """The level before the first interval and after each one."""
        return (self.first_level, *self.levels)

    @property
    def peak(self) -> int:
        """The string's highest level: the one that drives at the move's ``maxSpeed``."""
        return max(self.ladder) if self.peak_level is None else self.peak_level

    def speeds(self, max_speed: float) -> tuple[float, ...]:
        """The speed (m/s) of every level of :attr:`ladder` for a move whose ``maxSpeed`` is
        ``max_speed``: the highest level drives at ``max_speed``, each level below it
        :data:`SPEED_STEP` times slower, so no level is ever above ``max_speed``."""
        peak = self.peak
        return tuple(max_speed * SPEED_STEP ** (level - peak) for level in self.ladder)

    @property
    def shapeless(self) -> bool:
        """True when the intervals only hold: the string sets no more than the ends' behaviour.

        Such a move is driven time-optimally between its ends (a held speed is all the
        intervals ask for), like a move without a string.
        """
        return all(kind == "hold" for kind in self.intervals)

    def split(self, lengths: Sequence[float]) -> list[ControlPlan]:
        """Distribute the intervals over gear phases in proportion to their lengths.

        A path with cusps stops between phases; each phase gets a contiguous part of the string
        (largest-remainder rounding), the start behaviour goes to the first phase, the end
        behaviour to the last, and the ends at a cusp are normal.  Each share keeps its place on
        the whole string's ladder of levels, so its speeds are those of the whole string.
        """
        if len(lengths) <= 1:
            return [self]
        n = len(self.intervals)
        total = float(sum(lengths)) or 1.0
        quotas = [n * length / total for length in lengths]
        counts = [int(q) for q in quotas]
        # Hand the remaining characters to the largest remainders; ties go to the earlier phase.
        order = sorted(range(len(lengths)), key=lambda i: (-(quotas[i] - counts[i]), i))
        for i in order[: n - sum(counts)]:
            counts[i] += 1
        plans: list[ControlPlan] = []
        pos = 0
        ladder = self.ladder
        for i, count in enumerate(counts):
            start: StartMode = self.start if i == 0 else "normal"
            end: EndMode = self.end if i == len(counts) - 1 else "normal"
            share = self.intervals[pos : pos + count]
            plans.append(ControlPlan(self.text, start, end, share, ladder[pos], self.peak))
            pos += count
        return plans


UNSHAPED = ControlPlan(None, "normal", "normal", ())


def parse_control(control: str | None) -> ControlPlan:
    """Interpret a control string (normalised or raw) as a :class:`ControlPlan`.

    ``None`` is the unshaped move.  Raises ``ValueError`` like :func:`normalize_control`.
    """
    if control is None:
        return UNSHAPED
    text = normalize_control(control)
    n = len(text)
    kinds: list[IntervalKind] = []
    for i, c in enumerate(text):
        if c == "!" and 0 < i < n - 1:
            kinds.append("jump")
        else:
            kinds.append(_KIND_OF.get(c, "hold"))
    start: StartMode = "hard" if text[0] == "!" else "carry" if text[0] == "=" else "normal"
    end: EndMode = "hard" if text[-1] == "!" else "handover" if text[-1] == "=" else "normal"
    return ControlPlan(text, start, end, tuple(kinds))
