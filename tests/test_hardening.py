"""Faults and attacks on real runs: non-finite driver commands, escaped SUMO files, input
files that change under a resume, shadowing names in the working folder, a killed worker,
and what the manifest and the progress output say."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from drivers.base import CommandKind, DriverCommand, NonFiniteCommand
from moodcross.cli import build_parser, main
from moodcross.run_input import settings_from_cli
from sumo_net.world import additional_xml

SMALL = "participants = 2\nblocks = 4\ntrials_per_block = 1\nexplore_blocks = 2\nseed = 5\n"
REPLAY = "time,position\n0,0\n0.1,0.5\n0.2,1.2\n0.3,2.0\n"


def cli(*args: str, cwd: Path | None = None, env: dict | None = None,
        check: bool = True) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, "-m", "moodcross.cli", *args], capture_output=True,
                          text=True, cwd=cwd, env=env)
    if check and proc.returncode != 0:
        raise AssertionError(proc.stderr)
    return proc


def inproc(capsys, *args: str) -> tuple[int, str]:
    """`moodcross ARGS` in this process (fast: no interpreter and torch start-up)."""
    capsys.readouterr()
    code = main(list(args))
    return code, capsys.readouterr().err


def tables(run_dir: Path) -> tuple[bytes, bytes]:
    return (run_dir / "trials.csv").read_bytes(), (run_dir / "decisions.csv").read_bytes()


@pytest.mark.parametrize("make", [
    lambda: DriverCommand.forward(float("nan")),
    lambda: DriverCommand.reverse(float("inf")),
    lambda: DriverCommand(CommandKind.FORWARD, float("nan")),
    lambda: DriverCommand(CommandKind.REVERSE, -float("inf")),
    lambda: DriverCommand(CommandKind.FORWARD, "fast"),  # type: ignore[arg-type]
])
def test_non_finite_commands_are_refused(make) -> None:
    with pytest.raises(NonFiniteCommand, match="speed"):
        make()
    assert DriverCommand.forward(-3.0).speed == 0.0  # a negative forward speed still stops


INF_DRIVER = """
from drivers.base import DriverCommand

class Wild:
    def reset(self, *, mood, rng):
        pass
    def act(self, view):
        return DriverCommand.forward(5.0) if view.time < 1.0 else DriverCommand.reverse(1e400)

def make(params, rng):
    return Wild()
"""

EXIT_DRIVER = """
import sys
from drivers.base import DriverCommand

class Quitter:
    def reset(self, *, mood, rng):
        sys.exit(5)
    def act(self, view):
        return DriverCommand.forward(5.0)

def make(params, rng):
    return Quitter()
"""


@pytest.mark.parametrize(("source", "words"), [
    (INF_DRIVER, "participant 0, trial 1: driver 'plugin:make': returned a reverse command "
                 "with speed inf"),
    (EXIT_DRIVER, "participant 0: the driver called sys.exit(5)"),
])
def test_a_misbehaving_driver_fails_in_one_line(tmp_path: Path, source: str, words: str,
                                                monkeypatch, capsys) -> None:
    name = f"plugin{abs(hash(source))}"  # one module per source: imports are cached
    (tmp_path / f"{name}.py").write_text(source)
    (tmp_path / "small.toml").write_text(SMALL)
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    code, err = inproc(capsys, "run", "--config", "small.toml", "--out", "run", "--quiet",
                       "--no-report", "--driver", f"{name}:make", "--workers", "1")
    assert code == 2 and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert words.replace("plugin:", f"{name}:") in err, err
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert manifest["status"] == "failed"


def test_the_additional_file_escapes_what_the_network_names(crossing) -> None:
    injected = 'C2N"/><edgeData id="inj" file="/tmp/INJECTED.xml" period="1"/><r a="'
    spec = dataclasses.replace(crossing, human=dataclasses.replace(
        crossing.human, route=("S2C", injected)))
    root = ET.fromstring(additional_xml(spec))
    assert [e.tag for e in root] == ["vType", "route", "vType", "route"]
    assert root[3].get("edges") == f"S2C {injected}"


def test_resume_refuses_a_changed_replay_file(tmp_path: Path, monkeypatch, capsys) -> None:
    project = tmp_path / "project"
    project.mkdir()
    (project / "drive.csv").write_text(REPLAY)
    (project / "study.toml").write_text(SMALL + '[driver]\nname = "replay"\n'
                                                '[driver.params]\nfile = "drive.csv"\n')
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out = tmp_path / "run"
    # run from another folder: the relative file is the one beside the config
    monkeypatch.chdir(elsewhere)
    assert inproc(capsys, "run", "--config", str(project / "study.toml"), "--out", str(out),
                  "--quiet", "--no-report", "--workers", "1")[0] == 0
    recorded = (out / "config.toml").read_text()
    assert f'file = "{project / "drive.csv"}"' in recorded
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["inputs"]["driver.params.file"]["path"] == str(project / "drive.csv")
    (project / "drive.csv").write_text(REPLAY.replace("2.0", "2.1"))
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    code, err = inproc(capsys, "run", "--out", str(out), "--resume", "--quiet", "--no-report")
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert f"{project / 'drive.csv'}: changed since the run started" in err
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    # a different drive.csv in the folder resumed from is not silently used either
    (elsewhere / "drive.csv").write_text(REPLAY)
    (elsewhere / "study.toml").write_text((project / "study.toml").read_text())
    code, err = inproc(capsys, "run", "--config", "study.toml", "--out", str(out), "--resume",
                       "--quiet")
    assert code == 2 and "cannot resume with a different configuration" in err


def test_names_in_the_working_folder_shadow_nothing(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "crossing").mkdir()
    (tmp_path / "9").write_text("not a speed")
    assert main(["check-net", "crossing"]) == 0
    args = build_parser().parse_args(["run", "--net", "crossing", "--driver-param",
                                      "cruise_speed_mean=9"])
    args.argv = ["moodcross"]
    config, _ = settings_from_cli(args)
    assert config.network.spec == "crossing"
    assert dict(config.driver.params) == {"cruise_speed_mean": "9"}
    # a parameter declared as a path is resolved (and only such a one)
    (tmp_path / "d.csv").write_text(REPLAY)
    args = build_parser().parse_args(["run", "--driver", "replay", "--driver-param",
                                      "file=d.csv"])
    config, _ = settings_from_cli(args)
    assert dict(config.driver.params) == {"file": str(tmp_path / "d.csv")}


@pytest.mark.slow
def test_killing_one_worker_fails_only_the_participants_that_ran(tmp_path: Path, monkeypatch,
                                                                 capsys) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "four.toml").write_text(SMALL.replace("participants = 2", "participants = 4")
                                        .replace("trials_per_block = 1", "trials_per_block = 5"))
    assert inproc(capsys, "run", "--config", "four.toml", "--out", "whole", "--quiet",
                  "--no-report", "--workers", "2")[0] == 0
    proc = subprocess.Popen([sys.executable, "-m", "moodcross.cli", "run", "--config",
                             "four.toml", "--out", "run", "--quiet", "--no-report",
                             "--workers", "1"], cwd=tmp_path, stderr=subprocess.PIPE,
                            text=True)
    part = tmp_path / "run" / "parts" / "p000.trials.csv"
    deadline = time.monotonic() + 60
    while not (part.exists() and part.read_text().count("\n") >= 2):
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.005)
    worker = next(int(p.name) for p in Path("/proc").iterdir() if p.name.isdigit()
                  and _ppid(p) == proc.pid)
    os.kill(worker, signal.SIGKILL)
    proc.wait(timeout=30)
    err = proc.stderr.read()
    assert proc.returncode == 2 and "Traceback" not in err
    assert "1 participant(s) failed (0); first: participant 0: its worker process died" in err
    assert inproc(capsys, "run", "--out", "run", "--resume", "--quiet", "--no-report",
                  "--workers", "2")[0] == 0
    assert tables(tmp_path / "run") == tables(tmp_path / "whole")


def _ppid(proc_dir: Path) -> int:
    try:
        return int((proc_dir / "stat").read_text().rsplit(")", 1)[1].split()[1])
    except (OSError, IndexError, ValueError):
        return -1


@pytest.mark.slow
def test_manifest_and_plain_progress_of_a_run_with_its_report(tmp_path: Path, monkeypatch,
                                                              capsys) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "small.toml").write_text(SMALL)
    code, err = inproc(capsys, "run", "--config", "small.toml", "--out", "run", "--workers", "2")
    assert code == 0 and "\r" not in err  # stderr is not a terminal here: plain lines
    done = [line for line in err.splitlines() if " done (" in line]
    assert len(done) == 2 and done[-1].startswith("moodcross: participant ")
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert manifest["status"] == "finished" and manifest["format"] == "moodcross-run"
    assert (tmp_path / "run" / "report" / "report.md").exists()
    assert manifest["command"][:4] == ["moodcross", "run", "--config", "small.toml"]
    assert {"pandas", "scipy", "statsmodels", "torch", "libsumo"} <= set(manifest["versions"])
    if (Path(__file__).parents[1] / ".git").exists():
        assert len(manifest["commit"].removesuffix("-dirty")) == 40
    assert set(manifest["inputs"]) == {"network.spec", "network.net"}
    assert not (tmp_path / "run" / "tmp").exists()


def test_a_report_that_fails_leaves_report_failed(tmp_path: Path, monkeypatch) -> None:
    import moodcross.analysis.report

    def unwritable(run_dir: Path) -> Path:
        raise PermissionError(13, "Permission denied", str(run_dir / "report"))

    monkeypatch.setattr(moodcross.analysis.report, "write_report", unwritable)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "small.toml").write_text(SMALL)
    assert main(["run", "--config", "small.toml", "--out", "run", "--quiet",
                 "--workers", "1"]) == 2
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert manifest["status"] == "report_failed"
    assert (tmp_path / "run" / "trials.csv").exists()


def test_version() -> None:
    proc = cli("--version")
    assert proc.stdout.startswith("moodcross ") and np.char.isdigit(proc.stdout.split()[1][0])


def test_a_run_directory_in_use_is_refused(tmp_path: Path, monkeypatch, capsys) -> None:
    from moodcross import rundir
    from moodcross.config import parse_config

    monkeypatch.chdir(tmp_path)
    run = rundir.prepare(tmp_path / "run", parse_config(SMALL), resume=False, force=False)
    rundir.unlock(run)
    holder = subprocess.Popen([sys.executable, "-c", "import fcntl, os, sys, time; "
                               f"fd = os.open({str(run)!r}, os.O_RDONLY); "
                               "fcntl.flock(fd, fcntl.LOCK_EX); print(1, flush=True); "
                               "time.sleep(60)"], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "1"
        before = sorted(p.name for p in run.rglob("*"))
        code, err = inproc(capsys, "run", "--out", "run", "--resume", "--quiet", "--no-report")
        assert code == 2 and "run: in use by another moodcross run" in err
        assert sorted(p.name for p in run.rglob("*")) == before
    finally:
        holder.kill()
        holder.wait()
