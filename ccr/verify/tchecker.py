"""Export the timing model in TChecker's text format, for the open-source ``tck-reach``.

``tchecker_text(model)`` writes the network of
:func:`ccr.verify.uppaal.build_ta_model` (same locations, same integer bounds in 10 ms quanta):

- one process per robot, clocks ``x_<robot>`` and the show clock ``T``;
- a barrier ``b``: entering it does ``arr_b=arr_b+1`` into a committed location ``C<b>``; with
  ``arr_b<N`` it goes on to wait in ``W<b>``; the release is the n-party synchronisation
  ``sync:R1@go_b:...:Rn@go_b`` of the last arriver (still in committed ``C<b>``, guard
  ``arr_b==N``) and everyone waiting, so it happens at the last arrival;
- each conflict ``k`` gets an observer process ``obs_k`` whose location ``hit`` carries the label
  ``conflict_k``; it moves there by the synchronisation ``sync:A@c_k:B@c_k:obs_k@c_k`` of self
  loops ``provided: x>0`` on both robots' conflict locations: both inside for a positive time.

``tck-reach -a reach -l conflict_3 model.tck`` answers ``REACHABLE false`` when CCR's verdict that
conflict 3 cannot happen holds in the (slightly coarser, integer) model, ``true`` otherwise.
"""

from __future__ import annotations

from ccr.verify.uppaal import TALocation, TAModel

__all__ = ["tchecker_text"]


def _declarations(model: TAModel, name: str) -> list[str]:
    """The header: events, clocks and the barriers' arrival counters."""
    out = [
        f"# CCR timing model; clock bounds in units of {model.quantum * 1000:g} ms, rounded outwards",
        f"system:{name}",
        "",
        "event:tau",
    ]
    for b in sorted(model.barriers):
        out.append(f"event:go_{b}")
    for k, *_ in model.conflicts:
        out.append(f"event:c_{k}")
    out.append("")
    out.append("clock:1:T")
    for r in model.robots:
        out.append(f"clock:1:x_{model.idents[r]}")
    for b, n in sorted(model.barriers.items()):
        out.append(f"int:1:0:{n}:0:arr_{b}")
    return out


def _barrier_lines(model: TAModel, p: str, loc: TALocation, init: str, nxt: str) -> tuple[list[str], list[str]]:
    """Locations and edges of process ``p`` at a barrier location: entry, count, wait, release."""
    x = f"x_{p}"
    b = loc.barrier
    assert b is not None
    n = model.barriers[b]
    e_init = "initial: : " if f"E{b}" == init else ""
    locs = [f"location:{p}:E{b}{{{e_init}committed:}}", f"location:{p}:C{b}{{committed:}}"]
    edges = [
        f"edge:{p}:E{b}:C{b}:tau{{do: arr_{b}=arr_{b}+1}}",
        f"edge:{p}:C{b}:{loc.name}:tau{{provided: arr_{b}<{n}}}",
        f"edge:{p}:C{b}:{nxt}:go_{b}{{provided: arr_{b}=={n} : do: arr_{b}=0; {x}=0}}",
        f"edge:{p}:{loc.name}:{nxt}:go_{b}{{do: {x}=0}}",
    ]
    return locs, edges


def _process(model: TAModel, r: str, syncs: dict[int, list[str]]) -> list[str]:
    """Robot ``r``'s process; records in ``syncs`` the barriers it takes part in."""
    p = model.idents[r]
    x = f"x_{p}"
    locs = model.chains[r]

    def entry(k: int) -> str:
        loc = locs[k]
        return f"E{loc.barrier}" if loc.kind == "barrier" else loc.name

    init = entry(0)
    lines_loc: list[str] = []
    lines_edge: list[str] = []
    for k, loc in enumerate(locs):
        attrs = []
        if loc.kind == "timed":
            attrs.append(f"invariant: {x}<={loc.hi}")
        if loc.kind == "done":
            attrs.append("labels: done")
        if loc.name == init:
            attrs.insert(0, "initial:")
        braces = f"{{{' : '.join(attrs)}}}" if attrs else ""
        lines_loc.append(f"location:{p}:{loc.name}{braces}")
        if loc.kind == "barrier":
            more_locs, more_edges = _barrier_lines(model, p, loc, init, entry(k + 1))
            lines_loc.extend(more_locs)
            lines_edge.extend(more_edges)
            assert loc.barrier is not None
            syncs[loc.barrier].append(p)
        elif loc.kind == "timed":
            lines_edge.append(f"edge:{p}:{loc.name}:{entry(k + 1)}:tau{{provided: {x}>={loc.lo} : do: {x}=0}}")
        for c in loc.conflicts:
            lines_edge.append(f"edge:{p}:{loc.name}:{loc.name}:c_{c}{{provided: {x}>0}}")
    return ["", f"process:{p}", *lines_loc, *lines_edge]


def tchecker_text(model: TAModel, name: str = "ccr_show") -> str:
    """The TChecker document of ``model``."""
    out = _declarations(model, name)
    syncs: dict[int, list[str]] = {b: [] for b in model.barriers}
    for r in model.robots:
        out.extend(_process(model, r, syncs))
    for k, *_ in model.conflicts:
        out.append("")
        out.append(f"process:obs_{k}")
        out.append(f"location:obs_{k}:idle{{initial:}}")
        out.append(f"location:obs_{k}:hit{{labels: conflict_{k}}}")
        out.append(f"edge:obs_{k}:idle:hit:c_{k}")
    out.append("")
    for bi in sorted(syncs):
        if syncs[bi]:
            out.append("sync:" + ":".join(f"{p}@go_{bi}" for p in syncs[bi]))
    for k, ra, _la, rb, _lb in model.conflicts:
        ia, ib = model.idents[ra], model.idents[rb]
        out.append(f"sync:{ia}@c_{k}:{ib}@c_{k}:obs_{k}@c_{k}")
    return "\n".join(out) + "\n"
