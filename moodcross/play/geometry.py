"""The crossing in metres for drawing: lane outlines and each car's rectangle at a route arc,
from the same network files the simulation loads (any network spec)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import sumolib
from sumolib.geomhelper import polyLength, positionAtShapeOffset, rotationAtShapeOffset

from sumo_net.spec import NetworkSpec, RoutePath, VehicleSpec

Point = tuple[float, float]


@dataclass(frozen=True)
class Lane:
    shape: tuple[Point, ...]
    width: float
    factor: float  # shape length / lane length: SUMO lane positions are lane lengths


class Track:
    """Both cars' routes: their lanes' shapes, the drawing bounds and car rectangles."""

    def __init__(self, spec: NetworkSpec, margin: float = 5.0) -> None:
        self.spec = spec
        net = sumolib.net.readNet(str(spec.net_file), withInternal=True)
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
        x, y = positionAtShapeOffset(lane.shape, pos * lane.factor)
        return x, y, rotationAtShapeOffset(lane.shape, pos * lane.factor)

    def car(self, path: RoutePath, vtype: VehicleSpec, arc: float) -> list[Point]:
        """The car's four corners when its front bumper is `arc` m along its route."""
        x, y, angle = self.pose(path, arc)
        fx, fy = math.cos(angle), math.sin(angle)
        lx, ly = -fy * vtype.width / 2, fx * vtype.width / 2
        bx, by = x - fx * vtype.length, y - fy * vtype.length
        return [(x + lx, y + ly), (x - lx, y - ly), (bx - lx, by - ly), (bx + lx, by + ly)]
