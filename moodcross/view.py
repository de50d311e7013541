"""`moodcross view RUN_DIR --participant N --trial K`: a recorded trial in SUMO's own viewer.

The trial is re-simulated and checked against the run's records (moodcross.resim), then
replayed in `sumo-gui` through TraCI (libsumo's GUI mode is experimental; the `traci`
package comes with eclipse-sumo): both cars are placed at their recorded pose every step
(`moveToXY`, as SUMO's fcdReplay.py does), each AV decision is a point of interest on the
AV's route labelled with its point, action and model, and a label above the crossing shows
the music and the AV's current action. Without `--screenshot` the window opens paused:
sumo-gui's own Run and Step buttons play or step the trial, its delay slider sets the pace
(default: real time). `--screenshot FILE` writes the view at one moment and closes.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import sys
import tempfile
from pathlib import Path

from moodcross.errors import MoodcrossError
from moodcross.resim import TrialTrace, resimulate, run_spec, select
from sumo_net.spec import NetworkSpec

COLOURS = {"FAST": (0, 170, 0, 255), "SLOW": (230, 160, 0, 255), "BRAKE": (220, 0, 0, 255)}
_VIEW = "View #0"
_SETTINGS = """<viewsettings>
  <scheme name="moodcross">
    <pois poiExaggeration="3" poiName_show="1" poiName_size="45" poiName_constantSize="0"/>
    <vehicles vehicle_exaggeration="2"/>
  </scheme>
  <delay value="{delay}"/>
</viewsettings>
"""


def sumo_gui() -> str:
    """The sumo-gui of the eclipse-sumo wheel, or one line saying what is missing."""
    try:
        import sumo
    except ImportError:
        raise MoodcrossError("sumo-gui not found: install the eclipse-sumo wheel") from None
    path = Path(sumo.SUMO_HOME) / "bin" / "sumo-gui"
    if not path.exists():
        raise MoodcrossError(f"sumo-gui not found in {path.parent} (eclipse-sumo wheel)")
    return str(path)


def require_display() -> None:
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                  or os.environ.get("WAYLAND_DISPLAY")):
        raise MoodcrossError("no display for sumo-gui (DISPLAY is not set): run it on a desktop,"
                             " or under a virtual display: xvfb-run -a moodcross view ... "
                             "(Debian/Ubuntu: apt-get install xvfb)")


def closest_moment(trace: TrialTrace) -> int:
    """Index of the step where both cars are on the road and closest to each other."""
    best, index = math.inf, len(trace.steps) - 1
    for i, (_, cars) in enumerate(trace.steps):
        pos = {c.id: (c.x, c.y) for c in cars}
        if len(pos) == 2:
            d = math.dist(*pos.values())
            if d < best:
                best, index = d, i
    return index


def _status(trace: TrialTrace, time: float) -> str:
    plan = trace.plan
    done = [d for d in trace.decisions if float(d["time"]) <= time + 1e-6]
    action = f"{done[-1]['action']} at {done[-1]['point']} ({done[-1]['model']})" if done \
        else "-"
    return (f"participant {trace.participant} trial {trace.trial} | music {plan.mood} "
            f"({plan.song}) | t {time:.1f} s | AV {action}")


def view(run_dir: Path, participant: int, trial: int, screenshot: Path | None = None,
         at: float | None = None, delay_ms: float | None = None) -> Path | None:
    """Replay one recorded trial in sumo-gui; with `screenshot`, write the view at `at` s
    (default: when the cars are closest) to that file and return it."""
    if not run_dir.is_dir():
        raise MoodcrossError(f"{run_dir}: no such run directory")
    select(run_dir, participant, trial)  # a trial that was not recorded fails here
    gui = sumo_gui()
    require_display()
    _, spec = run_spec(run_dir)
    (trace,) = resimulate(run_dir, participant, [trial])
    if at is not None and not 0 < at <= trace.steps[-1][0] + 1e-9:
        raise MoodcrossError(f"--at must be in (0, {trace.steps[-1][0]:g}] s, the trial's "
                             f"length (got {at:g})")
    shot_step = None
    if screenshot is not None:
        shot_step = closest_moment(trace) if at is None else min(
            range(len(trace.steps)), key=lambda i: abs(trace.steps[i][0] - at))
    with tempfile.TemporaryDirectory(prefix="moodcross-view-") as tmp:
        _replay(gui, spec, trace, Path(tmp), screenshot, shot_step,
                spec.step_length * 1000 if delay_ms is None else delay_ms)
    return screenshot


def _replay(gui: str, spec: NetworkSpec, trace: TrialTrace, tmp: Path,
            screenshot: Path | None, shot_step: int | None, delay_ms: float) -> None:
    import traci

    from sumo_net.world import additional_xml

    additional = tmp / "cars.add.xml"
    additional.write_text(additional_xml(spec), encoding="utf-8")
    settings = tmp / "view.xml"
    settings.write_text(_SETTINGS.format(delay=0 if screenshot else delay_ms),
                        encoding="utf-8")
    cmd = [gui, "-n", str(spec.net_file), "--additional-files", str(additional),
           "--step-length", repr(spec.step_length), "--gui-settings-file", str(settings),
           "--window-size", "1000,760", "--no-step-log", "true", "--no-warnings", "true",
           "--collision.action", "none", "--time-to-teleport", "-1"]
    if screenshot is not None:
        cmd += ["--start", "true", "--quit-on-end", "true"]
    try:
        # traci prints every connection attempt ("Could not connect ... Retrying")
        with contextlib.redirect_stdout(io.StringIO()):
            traci.start(cmd, stdout=open(os.devnull, "w"))  # noqa: SIM115
    except Exception as exc:
        raise MoodcrossError(f"sumo-gui did not start: {exc}") from None
    try:
        _drive(traci, spec, trace, screenshot, shot_step)
    finally:
        with contextlib.suppress(Exception):
            traci.close()


def _drive(traci, spec: NetworkSpec, trace: TrialTrace, screenshot: Path | None,
           shot_step: int | None) -> None:  # type: ignore[no-untyped-def]
    first = {c.id: c for c in trace.steps[0][1]}
    for vid, car in (("av", spec.av), ("human", spec.human)):
        lane = (spec.av_path if vid == "av" else spec.human_path).lanes[0]
        traci.vehicle.add(vid, f"{vid}_route", typeID=f"{vid}_type", depart="now",
                          departLane=lane.rsplit("_", 1)[1], departPos=repr(car.depart_arc),
                          departSpeed="0")
        traci.vehicle.setSpeedMode(vid, 0)
    xs = [c.x for _, cars in trace.steps for c in cars]
    ys = [c.y for _, cars in trace.steps for c in cars]
    for i, d in enumerate(trace.decisions):
        t = float(d["time"])
        step = min(range(len(trace.steps)), key=lambda k: abs(trace.steps[k][0] - t))
        av = next((c for c in trace.steps[step][1] if c.id == "av"), first.get("av"))
        if av is None:
            continue
        colour = COLOURS.get(d["action"], (0, 0, 0, 255))
        # a numbered marker where the AV decided, its label in a list below the AV's road
        traci.poi.add(str(i + 1), av.x, av.y, colour, poiType="decision", layer=20,
                      width=2.5, height=2.5)
        traci.poi.add(f"{i + 1} {d['point']}: {d['action']} ({d['model']}) at {t:.1f} s",
                      (min(xs) + spec.conflict_xy[0]) / 2, min(ys) + 20.0 - 9.0 * i, colour,
                      poiType="decision-label", layer=20, width=0.1, height=0.1)
    label = ((min(xs) + max(xs)) / 2, max(ys) + 8.0)
    status = None
    traci.simulationStep()  # both cars enter at their start
    traci.gui.setBoundary(_VIEW, min(xs) - 15, min(ys) - 15, max(xs) + 15, max(ys) + 15)
    for i, (time, cars) in enumerate(trace.steps[1:], start=1):
        present = {c.id: c for c in cars}
        for vid in traci.vehicle.getIDList():
            if vid not in present:
                traci.vehicle.remove(vid)  # it arrived at the end of its route
        for c in present.values():
            edge = traci.lane.getEdgeID(c.lane)
            traci.vehicle.moveToXY(c.id, edge, int(c.lane.rsplit("_", 1)[1]), c.x, c.y,
                                   c.angle, keepRoute=2)
            traci.vehicle.setSpeed(c.id, c.speed)
        text = _status(trace, time)
        if status is not None:
            traci.poi.remove(status)
        status = text
        traci.poi.add(status, *label, (0, 0, 0, 255), poiType="status", layer=30)
        traci.simulationStep()
        if screenshot is not None and i == shot_step:
            screenshot.parent.mkdir(parents=True, exist_ok=True)
            traci.gui.screenshot(_VIEW, str(screenshot.resolve()))
            traci.simulationStep()  # sumo-gui writes the picture at the next step
            return
