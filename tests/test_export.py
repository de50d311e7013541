"""`moodcross export RUN_DIR --fcd DIR`: recorded trials re-simulated (checked against the
run's records) and written as SUMO FCD XML, read back by sumolib and by SUMO's own
traceExporter.py."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest
import sumolib

from moodcross.cli import main
from moodcross.resim import run_spec
from tests.conftest import small_run


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    return small_run(tmp_path_factory.mktemp("export"), participants=2)


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _fcd(path: Path) -> dict[float, dict[str, dict[str, str]]]:
    steps: dict[float, dict[str, dict[str, str]]] = {}
    for ts in sumolib.xml.parse(str(path), "timestep"):
        steps[float(ts.time)] = {v.id: {k: v.getAttribute(k) for k in
                                        ("x", "y", "angle", "speed", "lane", "pos")}
                                 for v in (ts.vehicle or [])}
    return steps


def test_one_trial_as_fcd_agrees_with_the_recorded_decisions(run, tmp_path, capsys):
    out = tmp_path / "fcd"
    assert main(["export", str(run), "--fcd", str(out), "--participant", "1",
                 "--trial", "3"]) == 0
    assert "1 trial(s) written" in capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == ["p001-t003.fcd.xml"]
    steps = _fcd(out / "p001-t003.fcd.xml")
    _, spec = run_spec(run)
    times = sorted(steps)
    assert times[0] == pytest.approx(spec.step_length)
    assert all(b - a == pytest.approx(spec.step_length)
               for a, b in zip(times, times[1:], strict=False))
    trial = next(r for r in _rows(run / "trials.csv")
                 if r["participant"] == "1" and r["trial"] == "3")
    decisions = [r for r in _rows(run / "decisions.csv")
                 if r["participant"] == "1" and r["trial"] == "3"]
    assert len(decisions) == int(trial["n_decisions"])
    paths = {"av": (spec.av_path, spec.av_conflict),
             "human": (spec.human_path, spec.human_conflict)}
    checked = 0
    for d in decisions:
        t = round(float(d["time"]), 6)
        if t == 0.0:
            continue  # the start: no step taken yet
        cars = steps[min(steps, key=lambda s: abs(s - t))]
        for car, column in (("av", "av_pos"), ("human", "human_pos")):
            if car not in cars:
                continue  # it had arrived
            path, conflict = paths[car]
            state = cars[car]
            arc = path.offsets[path.lanes.index(state["lane"])] + float(state["pos"])
            assert arc - conflict == pytest.approx(float(d[column]), abs=0.01)
            checked += 1
    if trial["av_time"]:  # the AV leaves SUMO at the step it arrives
        last = max(t for t, cars in steps.items() if "av" in cars)
        assert last + spec.step_length == pytest.approx(float(trial["av_time"]))
    assert checked > 0 or len(decisions) == 1


def test_sumo_trace_exporter_reads_the_fcd(run, tmp_path):
    import sumo

    out = tmp_path / "fcd"
    assert main(["export", str(run), "--fcd", str(out), "--participant", "0"]) == 0
    files = sorted(out.iterdir())
    recorded = [r["trial"] for r in _rows(run / "trials.csv") if r["participant"] == "0"]
    assert [f.name for f in files] == [f"p000-t{int(t):03d}.fcd.xml" for t in recorded]
    tool = Path(sumo.SUMO_HOME) / "tools" / "traceExporter.py"
    ns2 = tmp_path / "trace.tcl"
    done = subprocess.run([sys.executable, str(tool), "--fcd-input", str(files[0]),
                           "--ns2mobility-output", str(ns2)], capture_output=True, text=True,
                          env={**os.environ, "SUMO_HOME": sumo.SUMO_HOME})
    assert done.returncode == 0, done.stderr
    text = ns2.read_text()
    first = _fcd(files[0])[min(_fcd(files[0]))]
    # traceExporter numbers the vehicles in order of appearance: the AV first
    assert f"$node_(0) set X_ {float(first['av']['x']):g}" in text
    assert f"$node_(1) set Y_ {float(first['human']['y']):g}" in text


def test_a_run_whose_records_changed_is_refused(run, tmp_path, capsys):
    import shutil

    copy = tmp_path / "changed"
    shutil.copytree(run, copy)
    rows = (copy / "trials.csv").read_text().splitlines()
    fields = rows[1].split(",")
    fields[14] = "-1.5"  # participant 0, trial 1: another reward
    rows[1] = ",".join(fields)
    (copy / "trials.csv").write_text("\n".join(rows) + "\n")
    out = tmp_path / "fcd"
    assert main(["export", str(copy), "--fcd", str(out), "--participant", "0",
                 "--trial", "2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "re-simulated trial 1 differs" in err
    assert not list(out.glob("*.xml"))


@pytest.mark.parametrize(("extra", "message"), [
    (["--participant", "7"], "no recorded trials of participant 7"),
    (["--participant", "0", "--trial", "99"], "trial 99 is not recorded for participant 0"),
])
def test_bad_choices_are_one_line(run, tmp_path, capsys, extra, message):
    assert main(["export", str(run), "--fcd", str(tmp_path / "o"), *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert main(["export", str(tmp_path / "nowhere"), "--fcd", str(tmp_path / "o")]) == 2
    assert "no such run directory" in capsys.readouterr().err
