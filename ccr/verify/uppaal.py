"""Export the timing model as an UPPAAL network of timed automata (XML) with its queries.

``uppaal_xml(build_ta_model(network, conflicts))``.  The network (``docs/verification.md``,
"Timing"): one template per robot with a local clock ``x`` (reset on entering every location) and
a global clock ``T`` that is never reset.

- A run of the robot's steps between two cut points (segment ends, barriers, the ends of conflict
  pieces) is one location ``Lk`` with invariant ``x <= hi`` and the guard ``x >= lo`` on leaving.
  Bounds are integers in units of :data:`QUANTUM` (10 ms), rounded outwards (``lo`` down, ``hi``
  up), so the model allows every timing CCR allows, and a little more.
- A barrier ``b`` of ``N`` robots: entering it does ``arr_b++`` into a committed location; from
  there ``arr_b < N`` goes to the waiting location, ``arr_b == N`` sends ``go_b!`` (a broadcast
  channel), sets ``arr_b = 0`` and moves on; waiting robots leave on ``go_b?``.  The committed
  location makes the release happen at the last arrival, as in CCR's semantics.
- ``Done`` after the last step.

Queries: ``A[] (deadlock imply allDone)`` (a finished show is the only deadlock), one
``A[] not (R1.p && R2.q && R1.x > 0 && R2.x > 0)`` per conflict (both inside for a positive time,
CCR's notion of overlap; touching at an instant is not a collision here), and
``sup{not allDone}: T`` (the latest finish).  ``verifyta model.xml`` checks them all.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal
from xml.sax.saxutils import escape

from ccr.verify.stn import TimingNetwork

if TYPE_CHECKING:
    from ccr.verify.timing import Conflict

__all__ = ["QUANTUM", "TAModel", "build_ta_model", "uppaal_xml"]

#: Time quantum (s) of the exported integer clock bounds.
QUANTUM = 0.01

LocKind = Literal["timed", "barrier", "done"]


@dataclass
class TALocation:
    """A location of one robot's automaton: timed (bounds in quanta), a barrier wait, or done."""

    name: str
    kind: LocKind
    lo: int = 0
    hi: int = 0
    barrier: int | None = None
    conflicts: list[int] = field(default_factory=list)


@dataclass
class TAModel:
    """The exported network: per robot a chain of locations; barriers with their size."""

    robots: list[str]
    idents: dict[str, str]
    chains: dict[str, list[TALocation]]
    barriers: dict[int, int]
    conflicts: list[tuple[int, str, list[str], str, list[str]]]  # (k, a, locs a, b, locs b)
    quantum: float = QUANTUM


def _ident(name: str, taken: set[str]) -> str:
    base = re.sub(r"\W", "_", name)
    if not base or base[0].isdigit():
        base = "R_" + base
    out, k = base, 1
    while out in taken or out in {"T", "Done", "allDone", "system", "clock", "int", "chan"}:
        k += 1
        out = f"{base}_{k}"
    taken.add(out)
    return out


def _cuts(net: TimingNetwork, conflicts: Sequence[Conflict]) -> dict[str, set[int]]:
    """Where each robot's chain is cut into locations: at every change of segment, around every
    barrier and at both ends of every conflict's span."""
    cuts: dict[str, set[int]] = {r: set() for r in net.robots}
    for r in net.robots:
        chain = net.chains[r]
        prev_tag: object = None
        for k, st in enumerate(chain):
            tag = st.tag[:2] if isinstance(st.tag, tuple) else st.tag
            if st.is_barrier or tag != prev_tag:
                cuts[r].add(k)
            if st.is_barrier:
                cuts[r].add(k + 1)
            prev_tag = tag
        cuts[r].add(len(chain))
    for c in conflicts:
        for r, (p1, p2) in ((c.first, c.span_first), (c.second, c.span_second)):
            cuts[r].add(p1)
            if p2 is not None:
                cuts[r].add(p2)
    return cuts


def _locations(net: TimingNetwork, r: str, cuts: set[int], quantum: float) -> tuple[list[TALocation], dict[int, int]]:
    """Robot ``r``'s locations and the location that starts at each cut."""
    chain = net.chains[r]
    pts = sorted(p for p in cuts if 0 <= p <= len(chain))
    if not pts or pts[0] != 0:
        pts.insert(0, 0)
    locs: list[TALocation] = []
    at: dict[int, int] = {}
    for p, q in itertools.pairwise(pts):
        at[p] = len(locs)
        st = chain[p]
        if st.barrier is not None:
            locs.append(TALocation(f"W{st.barrier}", "barrier", barrier=st.barrier))
        else:
            lo = float(net.lo[r][p:q].sum())
            hi = float(net.hi[r][p:q].sum())
            # Outward rounding: the integer model contains every real timing.
            lo_q = max(0, math.floor(lo / quantum + 1e-9))
            hi_q = math.ceil(hi / quantum - 1e-9)
            locs.append(TALocation(f"L{len(locs)}", "timed", lo_q, max(hi_q, lo_q)))
    at[len(chain)] = len(locs)
    locs.append(TALocation("Done", "done"))
    return locs, at


def build_ta_model(net: TimingNetwork, conflicts: Sequence[Conflict], quantum: float = QUANTUM) -> TAModel:
    """Group the network's steps into locations cut at segments, barriers and conflict pieces."""
    taken: set[str] = set()
    idents = {r: _ident(r, taken) for r in net.robots}
    cuts = _cuts(net, conflicts)
    chains: dict[str, list[TALocation]] = {}
    loc_at: dict[str, dict[int, int]] = {}
    for r in net.robots:
        chains[r], loc_at[r] = _locations(net, r, cuts[r], quantum)
    out_conf: list[tuple[int, str, list[str], str, list[str]]] = []

    def span_locs(r: str, p1: int, p2: int | None) -> list[str]:
        at = loc_at[r]
        start = at[p1]
        end = at[p2] if p2 is not None else len(chains[r])
        names = [chains[r][i].name for i in range(start, max(end, start + 1))]
        return names

    for c in conflicts:
        la = span_locs(c.first, *c.span_first)
        lb = span_locs(c.second, *c.span_second)
        for nm in la:
            next(x for x in chains[c.first] if x.name == nm).conflicts.append(c.index)
        for nm in lb:
            next(x for x in chains[c.second] if x.name == nm).conflicts.append(c.index)
        out_conf.append((c.index, c.first, la, c.second, lb))
    barriers = {b: len(p) for b, p in net.participants.items()}
    return TAModel(list(net.robots), idents, chains, barriers, out_conf, quantum)


def _loc_xml(lid: str, name: str, invariant: str | None, committed: bool) -> str:
    inv = f'<label kind="invariant">{escape(invariant)}</label>' if invariant else ""
    com = "<committed/>" if committed else ""
    return f'    <location id="{lid}"><name>{name}</name>{inv}{com}</location>\n'


def _tr_xml(src: str, dst: str, guard: str = "", sync: str = "", assign: str = "") -> str:
    labels = ""
    if guard:
        labels += f'<label kind="guard">{escape(guard)}</label>'
    if sync:
        labels += f'<label kind="synchronisation">{escape(sync)}</label>'
    if assign:
        labels += f'<label kind="assignment">{escape(assign)}</label>'
    return f'    <transition><source ref="{src}"/><target ref="{dst}"/>{labels}</transition>\n'


def uppaal_xml(model: TAModel) -> str:
    """The UPPAAL 4.x document (DOCTYPE flat-1_2) of ``model``."""
    q = model.quantum
    decl = [
        f"// CCR timing model: one template per robot; clock bounds in units of {q * 1000:g} ms,",
        "// rounded outwards.  T is the show time (never reset).",
        "clock T;",
    ]
    for b, n in sorted(model.barriers.items()):
        decl.append(f"int[0,{n}] arr_{b} = 0;  // robots arrived at barrier {b}")
        decl.append(f"broadcast chan go_{b};")
    parts = []
    for r in model.robots:
        ident = model.idents[r]
        locs = model.chains[r]
        body: list[str] = []
        trans: list[str] = []
        ids = [f"{ident}_{k}" for k in range(len(locs))]
        extra: list[str] = []
        for k, loc in enumerate(locs):
            if loc.kind == "timed":
                body.append(_loc_xml(ids[k], loc.name, f"x <= {loc.hi}", False))
            else:
                body.append(_loc_xml(ids[k], loc.name, None, False))
        entry_of: dict[int, str] = {}
        for k, loc in enumerate(locs):
            if loc.kind != "barrier":
                continue
            bar = loc.barrier
            assert bar is not None
            b = bar
            e_id, c_id = f"{ident}_E{b}", f"{ident}_C{b}"
            extra.append(_loc_xml(e_id, f"E{b}", None, True))
            extra.append(_loc_xml(c_id, f"C{b}", None, True))
            entry_of[k] = e_id
            n = model.barriers[b]
            nxt = k + 1
            trans.append(_tr_xml(e_id, c_id, assign=f"arr_{b}++"))
            trans.append(_tr_xml(c_id, ids[k], guard=f"arr_{b} < {n}"))
            tgt = entry_of.get(nxt) or _entry_id(ident, locs, nxt, ids)
            trans.append(_tr_xml(c_id, tgt, guard=f"arr_{b} == {n}", sync=f"go_{b}!", assign=f"arr_{b} = 0, x = 0"))
            trans.append(_tr_xml(ids[k], tgt, sync=f"go_{b}?", assign="x = 0"))
        for k, loc in enumerate(locs):
            if loc.kind == "timed":
                tgt = _entry_id(ident, locs, k + 1, ids)
                trans.append(_tr_xml(ids[k], tgt, guard=f"x >= {loc.lo}", assign="x = 0"))
        init = _entry_id(ident, locs, 0, ids)
        parts.append(
            "  <template>\n"
            f"    <name>{ident}</name>\n"
            f"    <declaration>// robot {escape(r)}\nclock x;</declaration>\n"
            + "".join(body)
            + "".join(extra)
            + f'    <init ref="{init}"/>\n'
            + "".join(trans)
            + "  </template>\n"
        )
    all_done = " && ".join(f"{model.idents[r]}.Done" for r in model.robots) or "true"
    queries = [
        (f"A[] (deadlock imply ({all_done}))", "no deadlock except a finished show"),
    ]
    for k, ra, la, rb, lb in model.conflicts:
        ia, ib = model.idents[ra], model.idents[rb]
        in_a = " || ".join(f"{ia}.{n}" for n in la)
        in_b = " || ".join(f"{ib}.{n}" for n in lb)
        queries.append(
            (
                f"A[] not (({in_a}) && ({in_b}) && {ia}.x > 0 && {ib}.x > 0)",
                f"conflict {k}: {ra} and {rb} never inside these places at once",
            )
        )
    queries.append((f"sup{{not ({all_done})}}: T", f"latest finish, in units of {q:g} s"))
    qxml = "".join(
        f"    <query><formula>{escape(f)}</formula><comment>{escape(c)}</comment></query>\n" for f, c in queries
    )
    system = "system " + ", ".join(model.idents[r] for r in model.robots) + ";"
    return (
        '<?xml version="1.0" encoding="utf-8"?>\n'
        "<!DOCTYPE nta PUBLIC '-//Uppaal Team//DTD Flat System 1.1//EN' "
        "'http://www.it.uu.se/research/group/darts/uppaal/flat-1_2.dtd'>\n"
        "<nta>\n"
        f"  <declaration>{escape(chr(10).join(decl))}</declaration>\n"
        + "".join(parts)
        + f"  <system>{escape(system)}</system>\n"
        + f"  <queries>\n{qxml}  </queries>\n"
        + "</nta>\n"
    )


def _entry_id(ident: str, locs: list[TALocation], k: int, ids: list[str]) -> str:
    """Where a robot goes to enter location ``k``: barriers through their committed entry."""
    loc = locs[k]
    if loc.kind == "barrier":
        return f"{ident}_E{loc.barrier}"
    return ids[k]
