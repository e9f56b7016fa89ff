"""Random CCRScript shows for property tests: the whole language, as Hypothesis strategies.

A :class:`Show` is data (robots, forbidden areas, phases); :func:`render` writes it as a script.
Every instruction of the language appears: ``move`` / ``moveBacking``, the four circles (radii
on both sides of the robot's smallest turning radius, angles from 0 to more than a full turn),
``moveTo`` / ``moveToBacking`` with ``forward``, ``backward`` and ``smart``, ``wait``, the speed
settings ``maxSpeed`` / ``acceleration`` / ``deceleration`` for all robots or one, with a number,
``max`` or ``std``, control strings (every special character, at both ends and inside),
``synchronize`` over everyone or a subset, forbidden areas, and human performers.

A phase is what happens between two ``synchronize`` calls.  The instructions of different robots
inside a phase are independent, so :func:`render` can interleave them in any order (``order_seed``)
without changing the show; settings for *all* robots are order-sensitive, so they open the phase.
"""

from __future__ import annotations

import random
from dataclasses import dataclass

from hypothesis import settings
from hypothesis import strategies as st

__all__ = ["HEADER", "Phase", "RobotLine", "Show", "examples", "render", "shows"]

HEADER = "from ccr import *\nscene(width=12, depth=8)\n"
#: Where each robot may start: apart, so that the nominal plan is mostly collision free.
_STARTS = ((-4.0, 2.0), (0.0, 2.0), (4.0, 2.0), (-2.0, 5.5), (2.0, 5.5))
_HEADINGS = (0.0, 90.0, 180.0, 270.0, 30.0)


def examples(n: int) -> int:
    """``n`` examples at the default profile, scaled with the loaded profile's ``max_examples``.

    tests/conftest.py sets ``max_examples`` to 100 for ``dev`` and ``ci`` and 1000 for
    ``thorough``, so ``--hypothesis-profile=thorough`` runs ten times as many of each.
    """
    current = settings.default
    assert current is not None  # a profile is always loaded (tests/conftest.py)
    return max(1, n * current.max_examples // 100)


@dataclass(frozen=True)
class RobotLine:
    """A robot declaration: name, ``ev3`` or ``human``, start pose."""

    name: str
    kind: str
    x: float
    y: float
    heading: float

    @property
    def var(self) -> str:
        """The script variable holding this robot."""
        return self.name.lower()


@dataclass(frozen=True)
class Phase:
    """Settings for everyone, then each robot's instructions, then a ``synchronize``."""

    settings: tuple[str, ...]
    moves: tuple[tuple[str, tuple[str, ...]], ...]  # (robot name, instruction templates)
    sync: tuple[str, ...] | None  # None: no synchronize; (): everyone; else the members


@dataclass(frozen=True)
class Show:
    """A whole show as data."""

    robots: tuple[RobotLine, ...]
    areas: tuple[str, ...]
    phases: tuple[Phase, ...]


def _num(lo: float, hi: float, places: int = 3) -> st.SearchStrategy[str]:
    return st.floats(lo, hi).map(lambda v: f"{v:.{places}f}")


control = st.one_of(
    st.sampled_from(["=", "!", "++--", "!__!", "+=", "=-", "=+++", "++__++____----", "_!_", "-", "=!="]),
    st.text(alphabet="+-_=!x", min_size=1, max_size=8),
)
_ctrl = st.one_of(st.just(""), control.map(lambda c: f', "{c}"'))
_speed_value = st.one_of(st.sampled_from(["max", "std"]), _num(0.05, 0.6, 2))
_rate_value = st.one_of(st.sampled_from(["max", "std"]), _num(0.1, 2.0, 2))
_heading = st.sampled_from(["north", "east", "south", "west", "45", "300", "nne"])
_circles = ["circleLeft", "circleRight", "circleLeftBacking", "circleRightBacking"]


def _setting(robot: str) -> st.SearchStrategy[str]:
    """A speed setting; ``robot`` is ``""`` for everyone or the template ``{r}, ``."""
    return st.one_of(
        _speed_value.map(lambda v: f"maxSpeed({robot}{v})"),
        _rate_value.map(lambda v: f"acceleration({robot}{v})"),
        _rate_value.map(lambda v: f"deceleration({robot}{v})"),
    )


# One instruction of one robot, as a template: {r} the robot, {x} {y} its start position.
instruction = st.one_of(
    st.builds(lambda d, c: f"move({{r}}, {d}{c})", _num(0.0, 1.5), _ctrl),
    st.builds(lambda d, c: f"moveBacking({{r}}, {d}{c})", _num(0.0, 1.0), _ctrl),
    st.builds(
        lambda kind, r, a, c: f"{kind}({{r}}, {r}, {a}{c})",
        st.sampled_from(_circles),
        _num(0.05, 1.5),  # below 0.10 / 0.25 m: tighter than humans / EV3 robots can turn
        _num(0.0, 400.0, 1),
        _ctrl,
    ),
    st.builds(lambda t: f"wait({{r}}, {t})", _num(0.0, 2.0, 2)),
    st.builds(
        lambda kind, dx, dy, h, c: f"{kind}({{r}}, {{x}} + {dx}, {{y}} + {dy}, {h}{c})",
        st.sampled_from(["moveTo", "moveToBacking"]),
        _num(-1.0, 1.0, 2),
        _num(-1.0, 1.0, 2),
        _heading,
        _ctrl,
    ),
    st.builds(
        lambda dx, dy, h, o: f"moveTo({{r}}, pose({{x}} + {dx}, {{y}} + {dy}, {h}), {o})",
        _num(-1.0, 1.0, 2),
        _num(-1.0, 1.0, 2),
        _heading,
        st.sampled_from(["forward", "backward", "smart"]),
    ),
    _setting("{r}, "),
)


@st.composite
def _area(draw: st.DrawFn) -> str:
    x, y = draw(st.floats(-5.0, 4.0)), draw(st.floats(0.5, 7.0))
    w, d = draw(st.floats(0.2, 1.5)), draw(st.floats(0.2, 1.5))
    name = draw(st.sampled_from(["pit", "stairs", "audience"]))
    return f'forbiddenArea("{name}", color(0, 200, 0), {x:.2f}, {y:.2f}, {x + w:.2f}, {y + d:.2f})'


@st.composite
def shows(draw: st.DrawFn, max_robots: int = 3, max_phases: int = 3, max_moves: int = 3) -> Show:
    """A random show of 1..``max_robots`` robots (some human) in 1..``max_phases`` phases."""
    n = draw(st.integers(1, max_robots))
    names = ["A", "B", "C", "D", "E"][:n]
    robots = tuple(
        RobotLine(name, draw(st.sampled_from(["ev3", "ev3", "human"])), *_STARTS[i], _HEADINGS[i])
        for i, name in enumerate(names)
    )
    areas = tuple(draw(st.lists(_area(), max_size=2)))
    phases = []
    for _ in range(draw(st.integers(1, max_phases))):
        members = draw(st.one_of(st.just(()), st.lists(st.sampled_from(names), unique=True, min_size=1)))
        phases.append(
            Phase(
                settings=tuple(draw(st.lists(_setting(""), max_size=1))),
                moves=tuple((r, tuple(draw(st.lists(instruction, max_size=max_moves)))) for r in names),
                sync=draw(st.one_of(st.none(), st.just(tuple(members)))),
            )
        )
    return Show(robots, areas, tuple(phases))


def render(show: Show, order_seed: int | None = None) -> str:
    """The script of ``show``; with ``order_seed``, each phase's robots' lines are interleaved."""
    rng = random.Random(order_seed)
    lines = [HEADER, *(a + "\n" for a in show.areas)]
    by_name = {r.name: r for r in show.robots}
    for r in show.robots:
        kind = ", human" if r.kind == "human" else ""
        lines.append(f'{r.var} = robot("{r.name}"{kind}, color(100, 100, 100))\n')
        lines.append(f"initialPose({r.var}, {r.x}, {r.y}, {r.heading})\n")
    for phase in show.phases:
        lines.extend(s + "\n" for s in phase.settings)
        queues = {
            name: [t.format(r=by_name[name].var, x=by_name[name].x, y=by_name[name].y) for t in moves]
            for name, moves in phase.moves
        }
        order = [name for name, q in queues.items() for _ in q]
        if order_seed is not None:
            rng.shuffle(order)
        lines.extend(queues[name].pop(0) + "\n" for name in order)
        if phase.sync is not None:
            lines.append(f"synchronize({', '.join(by_name[m].var for m in phase.sync)})\n")
    return "".join(lines)
