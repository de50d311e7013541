"""The play window: the crossing top-down (the person's car red, the AV blue, as in the
paper's Fig. 1) beside a panel with the controls, the trial and block, the music and the last
trial's completion times; the keyboard and a gamepad as the human driver's live input."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from drivers.base import DriverView
from drivers.human import KEY_HELP, control_of
from moodcross.errors import MoodcrossError
from moodcross.play import require_pygame
from sumo_net.geometry import Point, Track
from sumo_net.spec import NetworkSpec
from sumo_net.world import Snapshot

GRASS, ROAD, LINE = (56, 104, 56), (84, 84, 88), (230, 230, 230)
AV_BLUE, HUMAN_RED = (30, 80, 230), (220, 30, 30)
PANEL, TEXT, DIM, WARN = (24, 24, 28), (235, 235, 235), (150, 150, 160), (255, 70, 60)
PAD_BUTTONS = {0: "up", 1: "down", 2: "r"}  # A / B / X (cross / circle / square)
PAD_HAT = {1: "up", -1: "down"}  # d-pad up / down


@dataclass
class Hud:
    """What the panel shows; the session updates it."""

    trial: str = ""
    block: str = ""
    music: str = ""
    placeholder: bool = False
    result: list[str] = field(default_factory=list)
    message: str = ""
    countdown: str = ""
    message_colour: tuple[int, int, int] = TEXT


class LiveKeys:
    """The keyboard's and gamepad's held keys; the human driver's live input source."""

    def __init__(self) -> None:
        self.keyboard: set[str] = set()
        self.pad: set[str] = set()
        self.held: frozenset[str] = frozenset()

    def control(self, view: DriverView) -> str | None:
        self.held = frozenset(self.keyboard | self.pad)
        return control_of(self.held)

    def release_all(self) -> None:
        self.keyboard.clear()
        self.pad.clear()


class PlayWindow:
    """One pygame window; `poll` reads input, `draw` paints a frame, `flip` shows it."""

    def __init__(self, spec: NetworkSpec, height: int = 640, panel: int = 340) -> None:
        pg = self.pg = require_pygame()
        pg.init()
        try:
            self.screen = pg.display.set_mode((height + panel, height))
        except pg.error as exc:
            raise MoodcrossError(f"cannot open the play window ({exc}); without a display "
                                 "set SDL_VIDEODRIVER=dummy") from None
        pg.display.set_caption("moodcross play")
        self.spec, self.track, self.map_size = spec, Track(spec), height
        self.font = pg.font.Font(None, 26)
        self.small = pg.font.Font(None, 22)
        self.big = pg.font.Font(None, 64)
        self.keys = LiveKeys()
        self.pads = [pg.joystick.Joystick(i) for i in range(pg.joystick.get_count())]
        x0, y0, x1, y1 = self.track.bounds
        self.scale = height / max(x1 - x0, y1 - y0)
        self.origin = (x0, y1)
        self.background = self._background()
        self._panel_cache: tuple[tuple, object] | None = None
        self._speed_y = 0

    # -- input -------------------------------------------------------------------------------

    def poll(self) -> bool:
        """Read pending events into the held keys; True if the person asked to pause (Esc or
        the window's close button)."""
        pg, pause = self.pg, False
        for event in pg.event.get():
            if event.type == pg.QUIT:
                pause = True
            elif event.type in (pg.KEYDOWN, pg.KEYUP):
                if event.key == pg.K_ESCAPE:
                    pause = pause or event.type == pg.KEYDOWN
                    continue
                name = pg.key.name(event.key)
                (self.keys.keyboard.add if event.type == pg.KEYDOWN
                 else self.keys.keyboard.discard)(name)
            elif event.type in (pg.JOYBUTTONDOWN, pg.JOYBUTTONUP) and event.button in PAD_BUTTONS:
                (self.keys.pad.add if event.type == pg.JOYBUTTONDOWN
                 else self.keys.pad.discard)(PAD_BUTTONS[event.button])
            elif event.type == pg.JOYHATMOTION:
                self.keys.pad.difference_update(PAD_HAT.values())
                if event.value[1] in PAD_HAT:
                    self.keys.pad.add(PAD_HAT[event.value[1]])
            elif event.type == pg.JOYDEVICEADDED:
                self.pads.append(pg.joystick.Joystick(event.device_index))
        return pause

    def ask_continue(self, hud: Hud, snap: Snapshot | None) -> bool:
        """The pause dialog: True to continue (Space / Enter), False to save and quit
        (Q, Esc, or closing the window again)."""
        pg = self.pg
        question = Hud(**{**hud.__dict__, "message": "Paused",
                          "result": ["Space / Enter: continue",
                                     "Q / Esc: save and quit (--resume continues)"]})
        while True:
            self.draw(snap, question)
            self.flip()
            for event in pg.event.get():
                if event.type == pg.QUIT:
                    return False
                if event.type == pg.KEYDOWN:
                    if event.key in (pg.K_SPACE, pg.K_RETURN, pg.K_KP_ENTER):
                        self.keys.release_all()  # keys let go while paused are not held
                        return True
                    if event.key in (pg.K_q, pg.K_ESCAPE):
                        return False
            pg.time.wait(20)

    # -- drawing -----------------------------------------------------------------------------

    def _px(self, p: Point) -> tuple[float, float]:
        return (p[0] - self.origin[0]) * self.scale, (self.origin[1] - p[1]) * self.scale

    def _background(self):
        pg = self.pg
        surface = pg.Surface((self.map_size, self.map_size))
        surface.fill(GRASS)
        for lane in self.track.lanes.values():
            width = max(2, round(lane.width * self.scale))
            points = [self._px(p) for p in lane.shape]
            pg.draw.lines(surface, ROAD, False, points, width)
            for p in points:  # round joints between segments
                pg.draw.circle(surface, ROAD, p, width / 2)
        for path, arc in ((self.spec.av_path, self.spec.av_stopline),
                          (self.spec.human_path, self.spec.human_stopline)):
            x, y, _ = self.track.pose(path, arc)
            pg.draw.circle(surface, LINE, self._px((x, y)), max(2, self.scale * 0.6))
        return surface

    def draw(self, snap: Snapshot | None, hud: Hud) -> None:
        """A frame: the cars where `snap` has them (None: at their start), then the panel."""
        pg, spec, screen = self.pg, self.spec, self.screen
        screen.blit(self.background, (0, 0))
        av_arc: float | None = spec.av.depart_arc
        human_arc: float | None = spec.human.depart_arc
        if snap is not None:
            av_arc = None if snap.av_done else snap.av_pos + spec.av_conflict
            human_arc = None if snap.human_done else snap.human_pos + spec.human_conflict
        for arc, path, vtype, colour in ((av_arc, spec.av_path, spec.av, AV_BLUE),
                                         (human_arc, spec.human_path, spec.human, HUMAN_RED)):
            if arc is not None:
                corners = [self._px(p) for p in self.track.car(path, vtype, arc)]
                pg.draw.polygon(screen, colour, corners)
        self._panel(snap, hud)
        if hud.message:
            text = self.big.render(hud.message, True, hud.message_colour)
            box = text.get_rect(center=(self.map_size / 2, self.map_size / 2))
            pg.draw.rect(screen, PANEL, box.inflate(30, 20))
            screen.blit(text, box)

    def _panel(self, snap: Snapshot | None, hud: Hud) -> None:
        # text rendering is the frame's main cost: redraw the panel only when it changes
        key = (hud.trial, hud.block, hud.music, hud.placeholder, tuple(hud.result),
               hud.countdown)
        if self._panel_cache is None or self._panel_cache[0] != key:
            self._panel_cache = key, self._render_panel(hud)
        self.screen.blit(self._panel_cache[1], (self.map_size, 0))
        if snap is not None and not snap.human_done:
            text = self.small.render(f"your speed {snap.human_speed * 3.6:.0f} km/h", True, DIM)
            self.screen.blit(text, (self.map_size + 18, self._speed_y))

    def _render_panel(self, hud: Hud):
        pg, x, y = self.pg, 18, 18
        surface = pg.Surface((self.screen.get_width() - self.map_size, self.map_size))
        surface.fill(PANEL)

        def line(text: str, font=self.font, colour=TEXT, gap: int = 6) -> None:
            nonlocal y
            surface.blit(font.render(text, True, colour), (x, y))
            y += font.get_linesize() + gap

        line("You drive the RED car", colour=HUMAN_RED)
        line("The BLUE car is the AV", colour=(120, 150, 255), gap=16)
        line(hud.block)
        line(hud.trial, gap=16)
        line(hud.music)
        if hud.placeholder:
            line("placeholder music, not a", self.small, WARN, 0)
            line("validated mood stimulus", self.small, WARN)
        y += 10
        for text in hud.result:
            line(text)
        if hud.countdown:
            line(hud.countdown, colour=DIM)
        y = self.map_size - 5 * (self.small.get_linesize() + 6) - 12
        self._speed_y = y
        y += self.small.get_linesize() + 6
        line("Controls:", self.small, DIM)
        for part in KEY_HELP.split(", "):
            line("  " + part, self.small, DIM, 2)
        line("  Esc = pause", self.small, DIM, 2)
        return surface

    def flip(self) -> None:
        self.pg.display.flip()

    def save(self, path: Path) -> None:
        self.pg.image.save(self.screen, str(path))

    def close(self) -> None:
        self.pg.display.quit()
