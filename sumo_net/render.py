"""Frames of the crossing without a display, and a pygame window for `render_mode="human"`.

The map (every lane of the network at its width, lane borders, stop lines, both routes and
the conflict point) is drawn once with Pillow; each frame draws the two cars on a copy (the
human's car red, the AV blue, as in the paper's figure 1; a white nose shows the heading)
and a side panel: time, music, both speeds, the AV's last action and its decision point, a
legend, and a crash banner.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np
import sumolib
from gymnasium.error import DependencyNotInstalled
from PIL import Image, ImageDraw, ImageFont
from sumolib.geomhelper import move2side, polyLength, positionAtShapeOffset, rotationAtShapeOffset

from sumo_net.spec import NetworkSpec, RoutePath, VehicleSpec
from sumo_net.world import Snapshot

GRASS, ROAD, BORDER, PANEL = (70, 115, 70), (85, 85, 90), (200, 200, 200), (28, 28, 34)
AV_BLUE, HUMAN_RED, CRASH = (30, 80, 230), (220, 30, 30), (255, 200, 0)
TEXT, DIM = (235, 235, 235), (150, 150, 160)
MOOD_COLOUR = {"happy": (250, 200, 60), "sad": (150, 120, 230)}


def require_pygame() -> None:
    """A clear error naming the extra when pygame is missing."""
    import importlib.util

    if importlib.util.find_spec("pygame") is None:
        raise DependencyNotInstalled("render_mode='human' needs pygame: "
                                     "pip install 'moodcross[viz]' (pygame-ce)")


class Renderer:
    """Draws `Snapshot`s of one network as RGB arrays of shape (size, size + panel, 3)."""

    def __init__(self, spec: NetworkSpec, size: int = 480, panel: int = 240,
                 margin: float = 5.0) -> None:
        self.spec = spec
        net = sumolib.net.readNet(str(spec.net_file), withInternal=True)
        lanes = [lane for edge in net.getEdges(withInternal=True) for lane in edge.getLanes()]
        # lane id -> (shape, shape length / lane length): SUMO positions are lane lengths
        self._shapes = {lane.getID(): (lane.getShape(),
                                       polyLength(lane.getShape()) / lane.getLength())
                        for lane in lanes}
        xs = [x for lane in lanes for x, _ in lane.getShape()]
        ys = [y for lane in lanes for _, y in lane.getShape()]
        self.x0, self.y1 = min(xs) - margin, max(ys) + margin
        span = max(max(xs) - min(xs), max(ys) - min(ys)) + 2 * margin
        self.scale = size / span  # pixels per metre
        self.size, self.panel = size, panel
        self.font = ImageFont.load_default(size=15)
        self.small = ImageFont.load_default(size=12)
        self.background = self._draw_map(net, lanes)

    def _px(self, x: float, y: float) -> tuple[float, float]:
        return (x - self.x0) * self.scale, (self.y1 - y) * self.scale

    def _line(self, draw: ImageDraw.ImageDraw, shape, colour, width_m: float) -> None:
        width = max(1, round(width_m * self.scale))
        draw.line([self._px(x, y) for x, y in shape], fill=colour, width=width, joint="curve")

    def _draw_map(self, net, lanes) -> Image.Image:
        image = Image.new("RGB", (self.size + self.panel, self.size), GRASS)
        draw = ImageDraw.Draw(image)
        for lane in lanes:
            self._line(draw, lane.getShape(), ROAD, lane.getWidth())
        for lane in lanes:
            if lane.getEdge().isSpecial():
                continue
            shape, half = lane.getShape(), lane.getWidth() / 2
            for side in (-half, half):
                self._line(draw, move2side(shape, side), BORDER, 0.15)
            if lane.getOutgoing() and lane.getEdge().getToNode().getType() != "dead_end":
                # stop line: across the lane's end
                (ax, ay), (bx, by) = shape[-2], shape[-1]
                d = math.hypot(bx - ax, by - ay) or 1.0
                nx, ny = -(by - ay) / d * half, (bx - ax) / d * half
                self._line(draw, [(bx + nx, by + ny), (bx - nx, by - ny)], TEXT, 0.5)
        spec = self.spec
        for path, colour in ((spec.av_path, AV_BLUE), (spec.human_path, HUMAN_RED)):
            for lane_id in path.lanes:
                self._line(draw, self._shapes[lane_id][0], _mix(colour, ROAD, 0.35), 0.4)
        cx, cy = self._px(*self._point(spec.av_path, spec.av_conflict))
        r = max(3.0, 1.2 * self.scale)
        draw.line([(cx - r, cy - r), (cx + r, cy + r)], fill=CRASH, width=2)
        draw.line([(cx - r, cy + r), (cx + r, cy - r)], fill=CRASH, width=2)
        draw.rectangle([self.size, 0, self.size + self.panel, self.size], fill=PANEL)
        self._legend(draw)
        return image

    def _legend(self, draw: ImageDraw.ImageDraw) -> None:
        x, y = self.size + 14, self.size - 92
        draw.text((x, y), "legend", font=self.small, fill=DIM)
        for k, (colour, label) in enumerate(((AV_BLUE, "AV (the agent)"),
                                             (HUMAN_RED, "human car (driver model)"),
                                             (CRASH, "conflict point / crash"))):
            yy = y + 18 + 18 * k
            draw.rectangle([x, yy + 2, x + 16, yy + 12], fill=colour)
            draw.text((x + 24, yy), label, font=self.small, fill=TEXT)
        draw.text((x, y + 74), "white nose: heading", font=self.small, fill=DIM)

    def _point(self, path: RoutePath, arc: float) -> tuple[float, float]:
        lane, pos = path.locate(min(max(arc, 0.0), path.length))
        shape, factor = self._shapes[lane]
        return positionAtShapeOffset(shape, pos * factor)

    def _car(self, path: RoutePath, vtype: VehicleSpec, arc: float):
        """The car's rectangle and its nose triangle (pixels) with its front at `arc`."""
        lane, pos = path.locate(min(max(arc, 0.0), path.length))
        shape, factor = self._shapes[lane]
        offset = min(pos * factor, polyLength(shape) - 1e-6)  # None exactly at the end
        x, y = positionAtShapeOffset(shape, offset)
        angle = rotationAtShapeOffset(shape, offset)  # radians, mathematical
        fx, fy = math.cos(angle), math.sin(angle)
        lx, ly = -fy * vtype.width / 2, fx * vtype.width / 2
        bx, by = x - fx * vtype.length, y - fy * vtype.length
        nose = vtype.length * 0.3
        body = [(x + lx, y + ly), (x - lx, y - ly), (bx - lx, by - ly), (bx + lx, by + ly)]
        tip = [(x, y), (x - fx * nose + lx * 0.8, y - fy * nose + ly * 0.8),
               (x - fx * nose - lx * 0.8, y - fy * nose - ly * 0.8)]
        return [self._px(*p) for p in body], [self._px(*p) for p in tip]

    def draw(self, snap: Snapshot, mood: str, action: tuple[str, str] | None) -> np.ndarray:
        """A frame of this snapshot; `action` is the AV's last (action, decision point)."""
        image = self.background.copy()
        draw = ImageDraw.Draw(image)
        spec = self.spec
        cars = ((snap.av_pos + spec.av_conflict, snap.av_done, spec.av_path, spec.av, AV_BLUE),
                (snap.human_pos + spec.human_conflict, snap.human_done, spec.human_path,
                 spec.human, HUMAN_RED))
        centres = []
        for arc, done, path, vtype, colour in cars:
            body, tip = self._car(path, vtype, arc)
            # a finished car has left the network: an outline at its route's end
            draw.polygon(body, fill=None if done else colour, outline=colour if done else
                         (0, 0, 0))
            if not done:
                draw.polygon(tip, fill=(255, 255, 255))
            centres.append(np.mean(body, axis=0))
        if snap.crashed:
            cx, cy = np.mean(centres, axis=0)
            r = max(8.0, 3.0 * self.scale)
            star = [(cx + (r if k % 2 == 0 else r / 2.2) * math.cos(k * math.pi / 8),
                     cy + (r if k % 2 == 0 else r / 2.2) * math.sin(k * math.pi / 8))
                    for k in range(16)]
            draw.polygon(star, fill=CRASH, outline=(200, 0, 0))
        self._panel(draw, snap, mood, action)
        return np.asarray(image)

    def _panel(self, draw: ImageDraw.ImageDraw, snap: Snapshot, mood: str,
               action: tuple[str, str] | None) -> None:
        x, f = self.size + 14, self.font
        draw.text((x, 12), self.spec.name, font=self.small, fill=DIM)
        draw.text((x, 32), f"t = {snap.time:5.1f} s", font=f, fill=TEXT)
        draw.text((x, 56), "music:", font=f, fill=TEXT)
        draw.text((x + 62, 56), mood, font=f, fill=MOOD_COLOUR.get(mood, TEXT))
        rows = (("AV", snap.av_speed, snap.av_done, AV_BLUE),
                ("human", snap.human_speed, snap.human_done, HUMAN_RED))
        for k, (name, speed, done, colour) in enumerate(rows):
            y = 88 + 24 * k
            draw.rectangle([x, y + 3, x + 12, y + 15], fill=colour)
            state = "finished" if done else f"{speed:5.1f} m/s"
            draw.text((x + 20, y), f"{name:6s} {state}", font=f, fill=TEXT)
        if action is None:
            text = "AV action: (none yet)"
        else:
            text = f"AV action: {action[0]}"
            draw.text((x, 166), f"decided at: {action[1]}", font=f, fill=TEXT)
        draw.text((x, 142), text, font=f, fill=TEXT)
        if snap.crashed:
            draw.rectangle([self.size + 8, 200, self.size + self.panel - 8, 236], fill=CRASH)
            draw.text((x + 4, 208), "CRASH", font=f, fill=(160, 0, 0))
        elif snap.timed_out:
            draw.text((x, 208), "time limit reached", font=f, fill=CRASH)


def _mix(a: tuple[int, int, int], b: tuple[int, int, int], w: float) -> tuple[int, ...]:
    return tuple(round(w * p + (1 - w) * q) for p, q in zip(a, b, strict=True))


class Window:
    """A pygame window showing frames at a given pace (`render_mode="human"`)."""

    def __init__(self, title: str) -> None:
        require_pygame()
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        import pygame

        self._pygame = pygame
        pygame.display.init()
        self._title = title
        self._screen: Any = None
        self._clock = pygame.time.Clock()

    def show(self, frame: np.ndarray, fps: float) -> None:
        pg = self._pygame
        if self._screen is None:
            self._screen = pg.display.set_mode((frame.shape[1], frame.shape[0]))
            pg.display.set_caption(self._title)
        self._screen.blit(pg.surfarray.make_surface(frame.swapaxes(0, 1)), (0, 0))
        pg.event.pump()
        pg.display.flip()
        self._clock.tick(fps)

    def close(self) -> None:
        self._pygame.display.quit()
