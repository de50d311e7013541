"""Top-down RGB pictures of the crossing without a display: the roads rasterised once from
the network's lane geometry, the two cars drawn on a copy each frame (the human's car red,
the AV blue, as in the paper's figure 1)."""

from __future__ import annotations

import math

import numpy as np
import sumolib
from sumolib.geomhelper import polyLength, positionAtShapeOffset, rotationAtShapeOffset

from sumo_net.spec import NetworkSpec, RoutePath, VehicleSpec

GRASS, ROAD, AV_BLUE, HUMAN_RED = (60, 110, 60), (90, 90, 90), (30, 80, 230), (220, 30, 30)


class Renderer:
    def __init__(self, spec: NetworkSpec, size: int = 400, margin: float = 5.0) -> None:
        self.spec = spec
        net = sumolib.net.readNet(str(spec.net_file), withInternal=True)
        lanes = [net.getLane(lane_id) for lane_id in (*spec.av_path.lanes,
                                                      *spec.human_path.lanes)]
        # lane id -> (shape, shape length / lane length): SUMO positions are lane lengths
        self._shapes = {lane.getID(): (lane.getShape(),
                                       polyLength(lane.getShape()) / lane.getLength())
                        for lane in lanes}
        xs = [x for lane in lanes for x, _ in lane.getShape()]
        ys = [y for lane in lanes for _, y in lane.getShape()]
        self.x0, self.y1 = min(xs) - margin, max(ys) + margin
        span = max(max(xs) - min(xs), max(ys) - min(ys)) + 2 * margin
        self.scale = size / span  # pixels per metre
        self.size = size
        self.background = np.empty((size, size, 3), dtype=np.uint8)
        self.background[:] = GRASS
        for lane in lanes:
            shape = lane.getShape()
            for (ax, ay), (bx, by) in zip(shape, shape[1:], strict=False):
                self._stroke(self.background, (ax, ay), (bx, by), lane.getWidth() / 2, ROAD)

    def _pixels(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (x - self.x0) * self.scale, (self.y1 - y) * self.scale

    def _grid(self, xs: list[float], ys: list[float], pad: float):
        """Pixel-centre coordinates (in metres) of the bounding box around some points."""
        px, py = self._pixels(np.array(xs), np.array(ys))
        c0 = int(max(0, np.floor(px.min() - pad * self.scale)))
        c1 = int(min(self.size, np.ceil(px.max() + pad * self.scale) + 1))
        r0 = int(max(0, np.floor(py.min() - pad * self.scale)))
        r1 = int(min(self.size, np.ceil(py.max() + pad * self.scale) + 1))
        cols, rows = np.meshgrid(np.arange(c0, c1) + 0.5, np.arange(r0, r1) + 0.5)
        return (slice(r0, r1), slice(c0, c1)), cols / self.scale + self.x0, \
            self.y1 - rows / self.scale

    def _stroke(self, image, a, b, half_width, colour) -> None:
        window, gx, gy = self._grid([a[0], b[0]], [a[1], b[1]], half_width)
        ax, ay = a
        dx, dy = b[0] - ax, b[1] - ay
        t = np.clip(((gx - ax) * dx + (gy - ay) * dy) / max(dx * dx + dy * dy, 1e-12), 0, 1)
        near = np.hypot(gx - (ax + t * dx), gy - (ay + t * dy)) <= half_width
        image[window][near] = colour

    def _fill(self, image, corners, colour) -> None:
        xs, ys = [c[0] for c in corners], [c[1] for c in corners]
        window, gx, gy = self._grid(xs, ys, 0.0)
        inside = np.ones(gx.shape, dtype=bool)
        sign = None
        for i in range(len(corners)):
            (x1, y1), (x2, y2) = corners[i], corners[(i + 1) % len(corners)]
            cross = (x2 - x1) * (gy - y1) - (y2 - y1) * (gx - x1)
            sign = np.sign(cross.sum()) if sign is None else sign
            inside &= cross * sign >= 0
        image[window][inside] = colour

    def _corners(self, path: RoutePath, vtype: VehicleSpec, arc: float):
        """The car's rectangle when its front bumper is `arc` metres along its route."""
        lane, pos = path.locate(arc)
        shape, factor = self._shapes[lane]
        x, y = positionAtShapeOffset(shape, pos * factor)
        angle = rotationAtShapeOffset(shape, pos * factor)  # radians, mathematical
        fx, fy = math.cos(angle), math.sin(angle)
        lx, ly = -fy * vtype.width / 2, fx * vtype.width / 2
        bx, by = x - fx * vtype.length, y - fy * vtype.length
        return [(x + lx, y + ly), (x - lx, y - ly), (bx - lx, by - ly), (bx + lx, by + ly)]

    def draw(self, av_arc: float | None, human_arc: float | None) -> np.ndarray:
        """A frame with the cars at these route positions (None: the car has left)."""
        image = self.background.copy()
        spec = self.spec
        for arc, path, vtype, colour in ((av_arc, spec.av_path, spec.av, AV_BLUE),
                                         (human_arc, spec.human_path, spec.human, HUMAN_RED)):
            if arc is not None:
                self._fill(image, self._corners(path, vtype, arc), colour)
        return image
