"""`moodcross export RUN_DIR --fcd DIR`: recorded trials as SUMO floating car data (the
`fcd-export` format that `sumo --fcd-output` writes), re-simulated and checked against the
run's records (moodcross.resim), so SUMO's own tools (plot_trajectories.py,
traceExporter.py, sumolib) read them."""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

from moodcross.errors import MoodcrossError
from moodcross.resim import TrialTrace, resimulate, select

_TYPES = {"av": "av_type", "human": "human_type"}


def fcd_name(participant: int, trial: int) -> str:
    return f"p{participant:03d}-t{trial:03d}.fcd.xml"


def write_fcd(trace: TrialTrace, path: Path) -> Path:
    """One trial as an fcd-export file: per time step each car's id, x, y, angle, type,
    speed, pos, lane (SUMO's attribute order and precision)."""
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f"<!-- moodcross: participant {trace.participant}, trial {trace.trial} "
             f"(block {trace.plan.block}, {trace.plan.mood} music, phase {trace.plan.phase}) "
             "-->",
             '<fcd-export xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" '
             'xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/fcd_file.xsd">']
    for time, cars in trace.steps:
        lines.append(f'    <timestep time="{time:.2f}">')
        for c in cars:
            lines.append(
                f"        <vehicle id={quoteattr(c.id)} x=\"{c.x:.2f}\" y=\"{c.y:.2f}\" "
                f"angle=\"{c.angle:.2f}\" type={quoteattr(_TYPES.get(c.id, c.id))} "
                f"speed=\"{c.speed:.2f}\" pos=\"{c.pos:.2f}\" lane={quoteattr(c.lane)} "
                'slope="0.00"/>')
        lines.append("    </timestep>")
    lines.append("</fcd-export>")
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    tmp.replace(path)
    return path


def export_fcd(run_dir: Path, out: Path, participant: int | None = None,
               trial: int | None = None) -> list[Path]:
    """Write the chosen recorded trials (default: all) into `out`, one file per trial."""
    if not run_dir.is_dir():
        raise MoodcrossError(f"{run_dir}: no such run directory")
    chosen = select(run_dir, participant, trial)
    if out.exists() and not out.is_dir():
        raise MoodcrossError(f"{out}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MoodcrossError(f"{out}: cannot create the folder: {exc.strerror or exc}") from None
    written = []
    for p, trials in sorted(chosen.items()):
        for trace in resimulate(run_dir, p, trials):
            try:
                written.append(write_fcd(trace, out / fcd_name(p, trace.trial)))
            except OSError as exc:
                raise MoodcrossError(f"{out}: cannot write: {exc.strerror or exc}") from None
    return written
