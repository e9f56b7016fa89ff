"""Shortest curvature-bounded paths: Dubins (one gear) and Reeds-Shepp (with cusps).

These are the physical lower bounds on path length for a robot whose turning radius is at
least ``r`` and the warm start of the continuous-curvature fit (:mod:`ccr.optimize.cc_fit`).

Everything here works in the *start frame*: the robot stands at the origin facing +x (math
convention, counter-clockwise yaw), so a move is a relative target ``(x, y, yaw)``.  Pieces are
frame-invariant (gear, length, curvature), so the caller re-anchors them at the real start pose.

Every candidate word is integrated in closed form and kept only if it reaches the target: a
guard against formula slips and the precision traps of Reeds-Shepp code near coincident poses.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from ccr.ir import Gear, PathPiece, Pose

_TWO_PI = 2.0 * math.pi
#: A candidate word must land within this distance (m, rad) of the target to be accepted.
_ACCEPT = 1e-6


@dataclass(frozen=True, slots=True)
class Word:
    """A shortest-path candidate: arcs and lines, each ``(gear, length, curvature)``.

    Curvature follows CCR's convention (positive with the centre on the robot's right).
    """

    family: str
    parts: tuple[tuple[Gear, float, float], ...]

    @property
    def length(self) -> float:
        """Total distance travelled (m)."""
        return float(sum(p[1] for p in self.parts))

    def pieces(self) -> tuple[PathPiece, ...]:
        """The word as path pieces (zero-length parts dropped, at least one piece kept)."""
        out = tuple(PathPiece(g, ln, k, k) for g, ln, k in self.parts if ln > 1e-12)
        return out or (PathPiece(1, 0.0, 0.0, 0.0),)


def relative_target(start: Pose, target: Pose) -> tuple[float, float, float]:
    """``target`` in the start frame: (ahead m, to the left m, yaw change rad counter-clockwise).

    The yaw change is folded into (-pi, pi]; the path decides how the heading winds.
    """
    h = math.radians(start.heading)
    dx, dy = target.x - start.x, target.y - start.y
    ahead = dx * math.sin(h) + dy * math.cos(h)
    left = -(dx * math.cos(h) - dy * math.sin(h))
    dyaw = -math.radians(target.heading - start.heading)
    return ahead, left, _wrap_pi(dyaw)


def _wrap_pi(a: float) -> float:
    a = math.fmod(a + math.pi, _TWO_PI)
    if a <= 0.0:
        a += _TWO_PI
    return a - math.pi


def _mod2pi(a: float) -> float:
    a = math.fmod(a, _TWO_PI)
    return a + _TWO_PI if a < 0.0 else a


def integrate_parts(parts: Sequence[tuple[Gear, float, float]]) -> tuple[float, float, float]:
    """End pose in the start frame (x, y, yaw unwrapped) after ``parts``, in closed form."""
    x = y = yaw = 0.0
    for gear, ln, k in parts:
        # CCR curvature is positive clockwise; math yaw rate is -gear * k.
        w = -gear * k
        if abs(k) < 1e-12:
            x += gear * ln * math.cos(yaw)
            y += gear * ln * math.sin(yaw)
        else:
            yaw1 = yaw + w * ln
            # dx/ds = gear cos(yaw), dyaw/ds = w  =>  x = x0 + gear (sin yaw1 - sin yaw0) / w.
            x += gear * (math.sin(yaw1) - math.sin(yaw)) / w
            y += gear * (math.cos(yaw) - math.cos(yaw1)) / w
            yaw = yaw1
    return x, y, yaw


def _reaches(parts: Sequence[tuple[Gear, float, float]], goal: tuple[float, float, float]) -> bool:
    x, y, yaw = integrate_parts(parts)
    return (
        math.hypot(x - goal[0], y - goal[1]) < _ACCEPT
        and abs(_wrap_pi(yaw - goal[2])) < _ACCEPT
    )


# --- Dubins ------------------------------------------------------------------------------------


def _dubins_words(alpha: float, beta: float, d: float) -> list[tuple[str, float, float, float]]:
    """(word, t, p, q) in the normalised problem (unit radius, goal at distance d on +x)."""
    sa, sb, ca, cb = math.sin(alpha), math.sin(beta), math.cos(alpha), math.cos(beta)
    cab = math.cos(alpha - beta)
    out: list[tuple[str, float, float, float]] = []
    # LSL
    p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sa - sb)
    if p2 >= 0.0:
        tmp = math.atan2(cb - ca, d + sa - sb)
        out.append(("LSL", _mod2pi(-alpha + tmp), math.sqrt(p2), _mod2pi(beta - tmp)))
    # RSR
    p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sb - sa)
    if p2 >= 0.0:
        tmp = math.atan2(ca - cb, d - sa + sb)
        out.append(("RSR", _mod2pi(alpha - tmp), math.sqrt(p2), _mod2pi(-beta + tmp)))
    # LSR
    p2 = -2.0 + d * d + 2.0 * cab + 2.0 * d * (sa + sb)
    if p2 >= 0.0:
        p = math.sqrt(p2)
        tmp = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2.0, p)
        out.append(("LSR", _mod2pi(-alpha + tmp), p, _mod2pi(-beta + tmp)))
    # RSL
    p2 = -2.0 + d * d + 2.0 * cab - 2.0 * d * (sa + sb)
    if p2 >= 0.0:
        p = math.sqrt(p2)
        tmp = math.atan2(ca + cb, d - sa - sb) - math.atan2(2.0, p)
        out.append(("RSL", _mod2pi(alpha - tmp), p, _mod2pi(beta - tmp)))
    # RLR
    c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sa - sb)) / 8.0
    if abs(c) <= 1.0:
        p = _mod2pi(_TWO_PI - math.acos(c))
        t = _mod2pi(alpha - math.atan2(ca - cb, d - sa + sb) + p / 2.0)
        out.append(("RLR", t, p, _mod2pi(alpha - beta - t + p)))
    # LRL
    c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sb - sa)) / 8.0
    if abs(c) <= 1.0:
        p = _mod2pi(_TWO_PI - math.acos(c))
        t = _mod2pi(-alpha - math.atan2(ca - cb, d + sa - sb) + p / 2.0)
        out.append(("LRL", t, p, _mod2pi(beta - alpha - t + p)))
    return out


def dubins_words(goal: tuple[float, float, float], radius: float, gear: Gear = 1) -> list[Word]:
    """All Dubins words from the origin to ``goal`` (start frame), shortest first.

    ``gear = -1`` solves the backward-only problem: Dubins of the robot turned round (both
    headings plus 180 degrees); a turn with the centre on the turned robot's right has its centre
    on the real robot's left, so curvatures change sign.
    """
    gx, gy, gyaw = goal
    yaw0 = 0.0 if gear == 1 else math.pi
    yaw1 = gyaw + (0.0 if gear == 1 else math.pi)
    dist = math.hypot(gx, gy)
    theta = math.atan2(gy, gx) if dist > 0.0 else 0.0
    alpha = _mod2pi(yaw0 - theta)
    beta = _mod2pi(yaw1 - theta)
    kappa = 1.0 / radius
    words: list[Word] = []
    for name, t, p, q in _dubins_words(alpha, beta, dist / radius):
        parts: list[tuple[Gear, float, float]] = []
        for letter, param in zip(name, (t, p, q), strict=True):
            # Forward Dubins: L is counter-clockwise, i.e. centre on the left, CCR k < 0.
            k = 0.0 if letter == "S" else (-kappa if letter == "L" else kappa)
            # Normalised lengths (unit radius) scale with r for lines and arcs alike.
            parts.append((gear, param * radius, -k if gear == -1 else k))
        if _reaches(parts, goal):
            words.append(Word(name if gear == 1 else name.lower(), tuple(parts)))
    words.sort(key=lambda w: w.length)
    return words


# --- Reeds-Shepp ---------------------------------------------------------------------------


def reeds_shepp_words(goal: tuple[float, float, float], radius: float) -> list[Word]:
    """All Reeds-Shepp words (the 48 families, via ``rsplan``) to ``goal``, shortest first."""
    from rsplan import planner  # lazily: pure Python, but only smart moves need it

    kappa = 1.0 / radius
    words: list[Word] = []
    for cand in planner._solve_path((0.0, 0.0, 0.0), goal, radius, 1.0):
        parts: list[tuple[Gear, float, float]] = []
        name = []
        for seg in cand.segments:
            gear: Gear = 1 if seg.direction == 1 else -1
            k = 0.0 if seg.type == "straight" else (-kappa if seg.type == "left" else kappa)
            parts.append((gear, abs(float(seg.length)), k))
            name.append(f"{seg.type[0].upper()}{'+' if gear == 1 else '-'}")
        if _reaches(parts, goal):
            words.append(Word("".join(name), tuple(parts)))
    words.sort(key=lambda w: w.length)
    return words


def shortest_word(goal: tuple[float, float, float], radius: float, mode: str) -> Word:
    """The shortest word for ``mode`` ('forward', 'backward' or 'smart')."""
    if mode == "smart":
        words = reeds_shepp_words(goal, radius)
    else:
        words = dubins_words(goal, radius, 1 if mode == "forward" else -1)
    if not words:  # cannot happen for a finite goal; keep the caller safe anyway
        raise ValueError(f"no {mode} path to {goal}")
    return words[0]
