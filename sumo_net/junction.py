"""Routes from a junction: an AV route and a human route that cross at one junction of a
net, for nets that come without a spec (netgenerate, netconvert, OpenStreetMap).

A candidate movement is a connection through the junction (an approach edge to an exit
edge, never a U-turn) for cars. Two movements form a pair when they come from different
approaches and leave by different exits; the pair's routes are the two movements extended
backwards (so the AV has room for its decision points) and forwards (so both cars clear the
junction), each along the straightest continuation. Pairs are tried best first: two straight
movements, then one, then turns; among equals the approaches closest to a right angle, then
the longest approaches. The first pair whose routes make a valid spec (one conflict point,
at this junction, an approach long enough to stop from FAST) wins. The AV is the car that
has the other one coming from its right, as on the shipped crossing.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import sumolib

from sumo_net.errors import NetworkError

APPROACH = 100.0  # m of route before the junction that the extension aims for
EXIT = 40.0  # m of route after the junction
_TURN_PENALTY = {"s": 0, "r": 1, "l": 1, "R": 2, "L": 2}


@dataclass(frozen=True, slots=True)
class Movement:
    """One way through the junction: approach edge -> exit edge, SUMO's direction code."""

    approach: Any  # sumolib Edge
    exit: Any
    direction: str  # s straight, r/l right/left, R/L partially

    @property
    def straight(self) -> bool:
        return self.direction == "s"


def _drivable(edge: Any) -> bool:
    return edge.getFunction() != "internal" and edge.allows("passenger")


def movements(node: Any) -> list[Movement]:
    """The junction's car movements (U-turns left out), one per (approach, exit) pair."""
    seen: dict[tuple[str, str], Movement] = {}
    for edge in node.getIncoming():
        if not _drivable(edge):
            continue
        for exit_edge, conns in edge.getOutgoing().items():
            if not _drivable(exit_edge):
                continue
            dirs = [c.getDirection() for c in conns if c.getDirection() in _TURN_PENALTY]
            if not dirs:
                continue
            best = min(dirs, key=_TURN_PENALTY.__getitem__)
            seen.setdefault((edge.getID(), exit_edge.getID()), Movement(edge, exit_edge, best))
    return sorted(seen.values(), key=lambda m: (m.approach.getID(), m.exit.getID()))


def _direction(edge: Any, at_end: bool) -> tuple[float, float]:
    """Unit heading of an edge at its end (entering the junction) or start (leaving it)."""
    shape = edge.getShape()
    (x1, y1), (x2, y2) = (shape[-2], shape[-1]) if at_end else (shape[0], shape[1])
    d = math.hypot(x2 - x1, y2 - y1) or 1.0
    return (x2 - x1) / d, (y2 - y1) / d


def _extend(start: Any, target: float, step: Callable[[Any], list[Any]],
            forward: bool) -> list[Any]:
    """Edges beyond `start` (exclusive) until `target` m, following the straightest car
    connection; stops at a dead end or before a junction the route has already passed (a
    U-turn or a loop would cross the route itself)."""
    out: list[Any] = []
    seen = {start.getFromNode().getID(), start.getToNode().getID()}
    edge, total = start, start.getLength()
    while total < target:
        heading = _direction(edge, at_end=forward)
        options = [e for e in step(edge) if _drivable(e) and
                   (e.getToNode() if forward else e.getFromNode()).getID() not in seen]
        if not options:
            break

        def bend(e: Any, h: tuple[float, float] = heading) -> tuple[float, str]:
            x, y = _direction(e, at_end=not forward)
            return (-(h[0] * x + h[1] * y), e.getID())

        nxt = min(options, key=bend)
        out.append(nxt)
        seen.add((nxt.getToNode() if forward else nxt.getFromNode()).getID())
        edge, total = nxt, total + nxt.getLength()
    return out


def _route(m: Movement) -> tuple[str, ...]:
    before = _extend(m.approach, APPROACH, lambda e: list(e.getIncoming()), forward=False)
    after = _extend(m.exit, EXIT, lambda e: list(e.getOutgoing()), forward=True)
    edges = [*reversed(before), m.approach, m.exit, *after]
    return tuple(e.getID() for e in edges)


def _pairs(node: Any) -> list[tuple[Movement, Movement]]:
    moves = movements(node)
    ranked = []
    for i, a in enumerate(moves):
        for b in moves[i + 1:]:
            if a.approach is b.approach or a.exit is b.exit:
                continue
            ax, ay = _direction(a.approach, at_end=True)
            bx, by = _direction(b.approach, at_end=True)
            cross = ax * by - ay * bx
            if abs(cross) < math.sin(math.radians(30)):
                continue  # parallel or opposite approaches: they do not cross, they meet
            # the AV has the human coming from its right: the human heads to the AV's left
            av, human = (a, b) if cross > 0 else (b, a)
            turns = _TURN_PENALTY[a.direction] + _TURN_PENALTY[b.direction]
            approach = min(a.approach.getLength(), b.approach.getLength())
            ranked.append(((-(a.straight + b.straight), turns, -round(abs(cross), 2),
                            -approach, av.approach.getID(), human.approach.getID()),
                           (av, human)))
    return [pair for _, pair in sorted(ranked, key=lambda r: r[0])]


def pick_routes(net: sumolib.net.Net, junction: str,
                build: Callable[[tuple[str, ...], tuple[str, ...]], Any]) -> Any:
    """The first pair of crossing routes at `junction` that `build(av, human)` accepts (it
    returns a spec or raises NetworkError); its result. A NetworkError names the junction
    and why nothing fits."""
    if not net.hasNode(junction):
        raise NetworkError(f"junction '{junction}' does not exist in the net (check-net NET "
                           "lists the junctions with a crossing pair)")
    node = net.getNode(junction)
    pairs = _pairs(node)
    if not pairs:
        raise NetworkError(f"junction '{junction}': no two car movements on crossing "
                           "approaches (check-net NET lists the junctions that have them)")
    first: str | None = None
    for av, human in pairs:
        try:
            spec = build(_route(av), _route(human))
        except NetworkError as exc:
            first = first or str(exc)
            continue
        if spec.junction == junction:
            return spec
        first = first or f"the routes cross at '{spec.junction}', not at '{junction}'"
    raise NetworkError(f"junction '{junction}': none of its {len(pairs)} crossing pair(s) "
                       f"makes a usable crossing; the best one: {first}")


def crossing_junctions(net: sumolib.net.Net,
                       build: Callable[[tuple[str, ...], tuple[str, ...]], Any]
                       ) -> list[tuple[str, Any]]:
    """Every junction where `pick_routes` succeeds, with the spec it picks, by junction ID."""
    found = []
    for node in sorted(net.getNodes(), key=lambda n: n.getID()):
        if node.getType() in ("dead_end", "internal") or len(node.getIncoming()) < 2:
            continue
        try:
            found.append((node.getID(), pick_routes(net, node.getID(), build)))
        except NetworkError:
            continue
    return found
