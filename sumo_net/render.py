"""Frames of the crossing without a display, and a pygame window for `render_mode="human"`.

The map (every lane of the network at its width, lane borders, stop lines, both routes and
the conflict point) is drawn once with Pillow, whole and zoomed on the junction; each frame
draws the two cars on copies (the human's car red, the AV blue, as in the paper's figure 1;
a white nose shows the heading) and a side panel: time, music, both speeds, the AV's last
action and its decision point, and a crash banner; a legend sits on the map.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np
from gymnasium.error import DependencyNotInstalled
from PIL import Image, ImageDraw, ImageFont
from sumolib.geomhelper import move2side

from sumo_net.geometry import RoutePath, Track, rectangle
from sumo_net.spec import NetworkSpec, VehicleSpec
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


class _View:
    """A window onto the network: world metres -> pixels of a `width` x `height` image."""

    def __init__(self, x0: float, y1: float, scale: float, width: int, height: int) -> None:
        self.x0, self.y1, self.scale, self.width, self.height = x0, y1, scale, width, height

    def px(self, x: float, y: float) -> tuple[float, float]:
        return (x - self.x0) * self.scale, (self.y1 - y) * self.scale


class Renderer:
    """Draws `Snapshot`s of one network as RGB arrays of shape (size, size + panel, 3): the
    map of both routes (left), and a panel (right) with the state and a zoom on the junction."""

    def __init__(self, spec: NetworkSpec, size: int = 480, panel: int = 256,
                 margin: float = 8.0, zoom_radius: float = 22.0) -> None:
        self.spec = spec
        self.track = Track(spec, margin=0.0)
        lanes = [lane for edge in self.track.net.getEdges(withInternal=True)
                 for lane in edge.getLanes()]
        x0, y0, x1, y1 = self.track.bounds
        span = max(x1 - x0, y1 - y0) + 2 * margin
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        self.size, self.panel = size, panel
        self.main = _View(cx - span / 2, cy + span / 2, size / span, size, size)
        self.conflict = self._point(spec.av_path, spec.av_conflict)
        inset = panel - 24
        self.zoom = _View(self.conflict[0] - zoom_radius, self.conflict[1] + zoom_radius,
                          inset / (2 * zoom_radius), inset, inset)
        self.inset_at = (size + 12, size - inset - 12)
        self.font = ImageFont.load_default(size=15)
        self.small = ImageFont.load_default(size=12)
        self._main_map = self._draw_map(self.main, lanes)
        self._zoom_map = self._draw_map(self.zoom, lanes)
        self.background = Image.new("RGB", (size + panel, size), PANEL)
        self.background.paste(self._main_map, (0, 0))
        draw = ImageDraw.Draw(self.background)
        self._legend(draw)
        x, y = self.inset_at
        draw.text((x, y - 18), f"junction, {2 * zoom_radius:.0f} m across", font=self.small,
                  fill=DIM)

    def _line(self, draw: ImageDraw.ImageDraw, view: _View, shape, colour,
              width_m: float) -> None:
        width = max(1, round(width_m * view.scale))
        draw.line([view.px(x, y) for x, y in shape], fill=colour, width=width, joint="curve")

    def _draw_map(self, view: _View, lanes) -> Image.Image:
        image = Image.new("RGB", (view.width, view.height), GRASS)
        draw = ImageDraw.Draw(image)
        for lane in lanes:
            self._line(draw, view, lane.getShape(), ROAD, lane.getWidth())
        for lane in lanes:
            if lane.getEdge().isSpecial():
                continue
            shape, half = lane.getShape(), lane.getWidth() / 2
            for side in (-half, half):
                self._line(draw, view, move2side(shape, side), BORDER, 0.15)
            if lane.getOutgoing():
                # stop line: across the lane's end, where it meets the junction
                (ax, ay), (bx, by) = shape[-2], shape[-1]
                d = math.hypot(bx - ax, by - ay) or 1.0
                nx, ny = -(by - ay) / d * half, (bx - ax) / d * half
                self._line(draw, view, [(bx + nx, by + ny), (bx - nx, by - ny)], TEXT, 0.5)
        spec = self.spec
        for path, colour in ((spec.av_path, AV_BLUE), (spec.human_path, HUMAN_RED)):
            for lane_id in path.lanes:
                self._line(draw, view, self.track.lanes[lane_id].shape, _mix(colour, ROAD, 0.35),
                           0.4)
        cx, cy = view.px(*self.conflict)
        r = max(3.0, 1.0 * view.scale)
        draw.line([(cx - r, cy - r), (cx + r, cy + r)], fill=CRASH, width=2)
        draw.line([(cx - r, cy + r), (cx + r, cy - r)], fill=CRASH, width=2)
        return image

    def _legend(self, draw: ImageDraw.ImageDraw) -> None:
        x, y = 8, self.size - 84
        draw.rectangle([x - 4, y - 4, x + 186, self.size - 6], fill=PANEL)
        for k, (colour, label) in enumerate(((AV_BLUE, "AV (the agent)"),
                                             (HUMAN_RED, "human car (driver model)"),
                                             (CRASH, "conflict point / crash"))):
            yy = y + 18 * k
            draw.rectangle([x, yy + 2, x + 16, yy + 12], fill=colour)
            draw.text((x + 24, yy), label, font=self.small, fill=TEXT)
        draw.text((x, y + 56), "white nose: heading", font=self.small, fill=DIM)

    def _point(self, path: RoutePath, arc: float) -> tuple[float, float]:
        x, y, _ = self.track.pose(path, min(max(arc, 0.0), path.length))
        return x, y

    def _car(self, path: RoutePath, vtype: VehicleSpec, arc: float):
        """The car's rectangle and its nose triangle (metres) with its front at `arc`."""
        x, y, angle = self.track.pose(path, min(max(arc, 0.0), path.length))
        fx, fy = math.cos(angle), math.sin(angle)
        body = rectangle(x, y, fx, fy, vtype.length, vtype.width)
        lx, ly = -fy * vtype.width / 2, fx * vtype.width / 2
        nose = vtype.length * 0.3
        tip = [(x, y), (x - fx * nose + lx * 0.8, y - fy * nose + ly * 0.8),
               (x - fx * nose - lx * 0.8, y - fy * nose - ly * 0.8)]
        return body, tip

    def draw(self, snap: Snapshot, mood: str, action: tuple[str, str] | None) -> np.ndarray:
        """A frame of this snapshot; `action` is the AV's last (action, decision point)."""
        spec = self.spec
        cars = []
        for arc, done, path, vtype, colour in (
                (snap.av_pos + spec.av_conflict, snap.av_done, spec.av_path, spec.av, AV_BLUE),
                (snap.human_pos + spec.human_conflict, snap.human_done, spec.human_path,
                 spec.human, HUMAN_RED)):
            cars.append((*self._car(path, vtype, arc), done, colour))
        image = self.background.copy()
        zoom = self._zoom_map.copy()
        for view, target in ((self.main, image), (self.zoom, zoom)):
            self._cars(ImageDraw.Draw(target), view, cars, snap.crashed)
        image.paste(zoom, self.inset_at)
        self._panel(ImageDraw.Draw(image), snap, mood, action)
        return np.asarray(image)

    def _cars(self, draw: ImageDraw.ImageDraw, view: _View, cars, crashed: bool) -> None:
        bodies = [[view.px(*p) for p in body] for body, *_ in cars]
        if crashed:  # under the cars, so that both stay visible
            cx, cy = np.mean([np.mean(b, axis=0) for b in bodies], axis=0)
            r = max(8.0, 2.5 * view.scale)
            star = [(cx + (r if k % 2 == 0 else r / 2.2) * math.cos(k * math.pi / 8),
                     cy + (r if k % 2 == 0 else r / 2.2) * math.sin(k * math.pi / 8))
                    for k in range(16)]
            draw.polygon(star, fill=CRASH, outline=(200, 0, 0))
        for corners, (_, tip, done, colour) in zip(bodies, cars, strict=True):
            # a finished car has left the network: an outline at its route's end
            draw.polygon(corners, fill=None if done else colour,
                         outline=colour if done else (0, 0, 0))
            if not done:
                draw.polygon([view.px(*p) for p in tip], fill=(255, 255, 255))

    def _panel(self, draw: ImageDraw.ImageDraw, snap: Snapshot, mood: str,
               action: tuple[str, str] | None) -> None:
        x, f = self.size + 14, self.font
        draw.text((x, 10), self.spec.name, font=self.small, fill=DIM)
        draw.text((x, 28), f"t = {snap.time:5.1f} s", font=f, fill=TEXT)
        draw.text((x, 50), "music:", font=f, fill=TEXT)
        draw.text((x + 62, 50), mood, font=f, fill=MOOD_COLOUR.get(mood, TEXT))
        rows = (("AV", snap.av_speed, snap.av_done, AV_BLUE),
                ("human", snap.human_speed, snap.human_done, HUMAN_RED))
        for k, (name, speed, done, colour) in enumerate(rows):
            y = 78 + 22 * k
            draw.rectangle([x, y + 3, x + 12, y + 15], fill=colour)
            state = "finished" if done else f"{speed:5.1f} m/s"
            draw.text((x + 20, y), f"{name:6s} {state}", font=f, fill=TEXT)
        if action is None:
            draw.text((x, 128), "AV action: none yet", font=f, fill=TEXT)
        else:
            draw.text((x, 128), f"AV action: {action[0]}", font=f, fill=TEXT)
            draw.text((x, 148), f"decided at: {action[1]}", font=f, fill=TEXT)
        if snap.crashed:
            draw.rectangle([self.size + 8, 172, self.size + self.panel - 8, 198], fill=CRASH)
            draw.text((x + 4, 176), "CRASH", font=f, fill=(160, 0, 0))
        elif snap.timed_out:
            draw.text((x, 176), "time limit reached", font=f, fill=CRASH)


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
