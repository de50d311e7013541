"""The lane geometry of the two routes, from the network file (sumolib): the lanes each car
drives through, the one point where the routes cross or merge, the stop lines, and a car's
pose and footprint at any arc length along its route (for drawing)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import sumolib
from sumolib.geomhelper import (
    intersectsAtLengths2D,
    polyLength,
    positionAtShapeOffset,
    rotationAtShapeOffset,
)

from sumo_net import timing
from sumo_net.errors import NetworkError

if TYPE_CHECKING:
    from sumo_net.spec import NetworkSpec, VehicleSpec

_MERGE_TOLERANCE = 1.0  # m: crossings this close to a merge point are the merge itself
_NOT_IN_IDS = frozenset(" \t\n\r|\\'\";,:!<>&*?")  # characters SUMO refuses in a net ID
Point = tuple[float, float]


@dataclass(frozen=True, slots=True)
class RoutePath:
    """The lanes a car drives through, internal (junction) lanes included, in order."""

    lanes: tuple[str, ...]
    offsets: tuple[float, ...]  # arc length at the start of each lane, m
    length: float  # arc length of the route's end, m
    speeds: tuple[float, ...]  # each lane's speed limit, m/s

    def arc(self, lane_index: int, lane_pos: float) -> float:
        return self.offsets[lane_index] + lane_pos

    def locate(self, arc: float) -> tuple[str, float]:
        """The lane and lane position at `arc` (clamped to the route)."""
        arc = min(max(arc, 0.0), self.length)
        index = max(i for i, start in enumerate(self.offsets) if start <= arc)
        return self.lanes[index], arc - self.offsets[index]


def route_path(where: str, net: sumolib.net.Net, who: str,
                route: tuple[str, ...]) -> RoutePath:
    edges = []
    for edge_id in route:
        bad = sorted(set(edge_id) & _NOT_IN_IDS)
        if bad:  # SUMO's own rule for IDs (SUMOXMLDefinitions::isValidNetID)
            raise NetworkError(f"{where}: {who} route: edge ID {edge_id!r} contains "
                               f"{''.join(bad)!r}, which SUMO does not allow in an ID")
        if not net.hasEdge(edge_id):
            raise NetworkError(f"{where}: {who} route: edge '{edge_id}' does not exist in the net")
        edge = net.getEdge(edge_id)
        if edge.getFunction() == "internal":
            raise NetworkError(f"{where}: {who} route: '{edge_id}' is an internal edge")
        edges.append(edge)
    # Lane-change mode 0 keeps a car on its lane, so pick lanes that connect straight through,
    # starting from the rightmost lane of the first edge that can reach the next edge.
    lanes: list[Any] = []
    for start in edges[0].getLanes():
        lanes = _follow(net, start, edges)
        if lanes:
            break
    if not lanes:
        broken = next(f"'{a.getID()}' -> '{b.getID()}'"
                      for a, b in zip(edges, edges[1:], strict=False) if b not in a.getOutgoing())
        raise NetworkError(f"{where}: {who} route is not connected: no lane leads {broken}")
    offsets, arc = [], 0.0
    for lane in lanes:
        offsets.append(arc)
        arc += lane.getLength()
    return RoutePath(tuple(lane.getID() for lane in lanes), tuple(offsets), arc,
                     tuple(float(lane.getSpeed()) for lane in lanes))


def _follow(net: sumolib.net.Net, start: Any, edges: list[Any]) -> list[Any]:
    """Lanes from `start` along `edges`, through each connection's internal lanes, or []."""
    lanes = [start]
    lane = start
    for nxt in edges[1:]:
        conns = [c for c in lane.getOutgoing() if c.getToLane().getEdge() is nxt]
        if not conns:
            return []
        via = conns[0].getViaLaneID()
        while via:  # a junction with an internal junction chains several internal lanes
            via_lane = net.getLane(via)
            lanes.append(via_lane)
            inner = [c for c in via_lane.getOutgoing() if c.getViaLaneID()]
            via = inner[0].getViaLaneID() if inner else ""
        lane = conns[0].getToLane()
        lanes.append(lane)
    return lanes


def conflict_geometry(where: str, net: sumolib.net.Net, av: RoutePath,
              human: RoutePath) -> dict[str, Any]:
    """Find the one point where the two routes cross (or merge) from the lane geometry."""
    shared = [lane for lane in av.lanes if lane in human.lanes]
    # (av arc, human arc, xy, crossing angle, width of the human lane)
    points: list[tuple[float, float, tuple[float, float], float, float]] = []
    for ia, a_id in enumerate(av.lanes):
        a = net.getLane(a_id)
        a_shape = a.getShape()
        a_scale = a.getLength() / max(polyLength(a_shape), 1e-9)
        for ih, h_id in enumerate(human.lanes):
            if a_id == h_id:
                continue
            h = net.getLane(h_id)
            h_shape = h.getShape()
            h_scale = h.getLength() / max(polyLength(h_shape), 1e-9)
            for d in intersectsAtLengths2D(a_shape, h_shape):
                xy = sumolib.geomhelper.positionAtShapeOffset(a_shape, d)
                dh = sumolib.geomhelper.polygonOffsetWithMinimumDistanceToPoint(xy, h_shape)
                angle = _heading(a_shape, d) - _heading(h_shape, dh)
                points.append((av.arc(ia, d * a_scale), human.arc(ih, dh * h_scale), tuple(xy),
                               angle, h.getWidth()))
    if shared:
        first = shared[0]
        if av.lanes.index(first) == 0 or human.lanes.index(first) == 0:
            raise NetworkError(f"{where}: the routes share their first lane '{first}': "
                               "they diverge, they do not cross or merge")
        xy = tuple(net.getLane(first).getShape()[0])
        merge = (av.offsets[av.lanes.index(first)], human.offsets[human.lanes.index(first)], xy,
                 0.0, net.getLane(first).getWidth())
        points = [p for p in points if math.dist(p[2], xy) > _MERGE_TOLERANCE]
        if points:
            raise NetworkError(f"{where}: the routes both cross and merge; exactly one conflict "
                               "point is supported")
        points = [merge]
    unique: list[tuple[float, float, tuple[float, float], float, float]] = []
    for p in sorted(points):
        if not unique or math.dist(unique[-1][2], p[2]) > _MERGE_TOLERANCE:
            unique.append(p)
    if not unique:
        raise NetworkError(f"{where}: the AV route and the human route never meet")
    if len(unique) > 1:
        where_xy = "; ".join(f"({p[2][0]:.1f}, {p[2][1]:.1f})" for p in unique)
        raise NetworkError(f"{where}: the routes meet at {len(unique)} points ({where_xy}); "
                           "exactly one conflict point is supported")
    av_arc, human_arc, xy, angle, human_width = unique[0]
    av_stop, node = _stopline(net, av, av_arc)
    human_stop, _ = _stopline(net, human, human_arc)
    kind = node.getType()
    if kind == "unregulated":
        raise NetworkError(f"{where}: junction '{node.getID()}' is 'unregulated': SUMO never "
                           "detects collisions there; rebuild it as 'priority'")
    return {"junction": node.getID(), "conflict_xy": (float(xy[0]), float(xy[1])),
            "av_conflict": av_arc, "human_conflict": human_arc, "av_stopline": av_stop,
            "human_stopline": human_stop,
            "tls": node.getTLSID() if kind.startswith("traffic_light") else None,
            "junction_type": kind,
            "av_zone": timing.zone_entry(av_arc, human_width, angle)}


def _heading(shape: Sequence[tuple[float, float]], offset: float) -> float:
    """Direction of a lane shape at `offset`, radians (sumolib gives None at its very end)."""
    offset = min(max(offset, 0.0), max(polyLength(shape) - 1e-6, 0.0))
    angle = sumolib.geomhelper.rotationAtShapeOffset(shape, offset)
    return float(angle) if angle is not None else 0.0


def _stopline(net: sumolib.net.Net, path: RoutePath, arc: float) -> tuple[float, Any]:
    """The end of the last normal lane before `arc` and the junction that follows it."""
    index = max(i for i, start in enumerate(path.offsets) if start <= arc)
    if path.offsets[index] == arc and index > 0:
        index -= 1  # a merge point is the start of a lane: the junction lies before it
    while index > 0 and path.lanes[index].startswith(":"):
        index -= 1
    lane = net.getLane(path.lanes[index])
    if index + 1 >= len(path.lanes) or not path.lanes[index + 1].startswith(":"):
        raise NetworkError(f"{lane.getEdge().getID()}: the net has no internal links at the "
                           "conflict (built with --no-internal-links?): SUMO could never "
                           "detect a collision on the junction")
    return path.offsets[index] + lane.getLength(), lane.getEdge().getToNode()


@dataclass(frozen=True)
class Lane:
    shape: tuple[Point, ...]
    width: float
    factor: float  # shape length / lane length: SUMO lane positions are lane lengths


class Track:
    """Both cars' routes in metres for drawing: their lanes' shapes, the bounds, and a car's
    pose and rectangle at any arc along its route (the same files the simulation loads)."""

    def __init__(self, spec: NetworkSpec, margin: float = 5.0) -> None:
        self.spec = spec
        self.net = net = sumolib.net.readNet(str(spec.net_file), withInternal=True)
        self.lanes: dict[str, Lane] = {}
        for lane_id in (*spec.av_path.lanes, *spec.human_path.lanes):
            lane = net.getLane(lane_id)
            shape = tuple((float(x), float(y)) for x, y in lane.getShape())
            self.lanes[lane_id] = Lane(shape, float(lane.getWidth()),
                                       polyLength(shape) / lane.getLength())
        xs = [x for lane in self.lanes.values() for x, _ in lane.shape]
        ys = [y for lane in self.lanes.values() for _, y in lane.shape]
        self.bounds = (min(xs) - margin, min(ys) - margin, max(xs) + margin, max(ys) + margin)

    def pose(self, path: RoutePath, arc: float) -> tuple[float, float, float]:
        """(x, y, heading in radians, mathematical) of a front bumper `arc` m along a route."""
        lane_id, pos = path.locate(arc)
        lane = self.lanes[lane_id]
        # sumolib gives no rotation exactly at a shape's end
        offset = min(pos * lane.factor, polyLength(lane.shape) - 1e-6)
        x, y = positionAtShapeOffset(lane.shape, offset)
        return x, y, rotationAtShapeOffset(lane.shape, offset)

    def car(self, path: RoutePath, vtype: VehicleSpec, arc: float) -> list[Point]:
        """The car's four corners when its front bumper is `arc` m along its route."""
        x, y, angle = self.pose(path, arc)
        return rectangle(x, y, math.cos(angle), math.sin(angle), vtype.length, vtype.width)


def rectangle(x: float, y: float, fx: float, fy: float, length: float,
              width: float) -> list[Point]:
    """A car's four corners (front left, front right, rear right, rear left) from its front
    bumper's centre (x, y) and its unit forward vector (fx, fy)."""
    lx, ly = -fy * width / 2, fx * width / 2
    bx, by = x - fx * length, y - fy * length
    return [(x + lx, y + ly), (x - lx, y - ly), (bx - lx, by - ly), (bx + lx, by + ly)]
