"""`moodcross sweep` and `moodcross compare` on real SUMO: 2 seeds x 2 drivers of a small study,
each run equal to the same run made alone, reruns skip, one comparison row per run; and the
sweep file's format and its errors."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from moodcross.cli import main
from moodcross.sweep import SweepError, load_sweep
from tests.procs import alive, descendants

# 2 blocks x 2 trials: one exploration block, one exploitation trial per model
SMALL = "participants = 2\nblocks = 2\ntrials_per_block = 2\nexplore_blocks = 1\n"
SWEEP = 'base = "small.toml"\n[axes]\nseed = [0, 1]\ndriver = ["mood", "mood-blind"]\n'
RUNS = ("seed-0__driver-mood", "seed-0__driver-mood-blind", "seed-1__driver-mood",
        "seed-1__driver-mood-blind")


def moodcross(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, "-m", "moodcross.cli", *args], capture_output=True,
                          text=True)
    if check and proc.returncode != 0:
        raise AssertionError(f"moodcross {' '.join(args)} failed:\n{proc.stderr}")
    return proc


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def swept(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("sweep")
    write(root / "small.toml", SMALL)
    sweep = write(root / "sweep.toml", SWEEP)
    proc = moodcross("sweep", str(sweep), "--out", str(root / "out"), "--workers", "2")
    write(root / "sweep.err", proc.stderr)
    return root, root / "out"


@pytest.mark.slow
def test_progress_to_a_file_is_one_plain_line_per_run(swept):
    root, _ = swept
    err = (root / "sweep.err").read_text()
    assert "\r" not in err  # no bar redraws in a log file
    lines = [ln for ln in err.splitlines() if ln.startswith("moodcross: run ")]
    # runs go side by side (two lanes here), so a line per run in the order they finish
    assert sorted(ln.split(" done (")[0] for ln in lines) == [f"moodcross: run {n}"
                                                                for n in sorted(RUNS)]
    assert [ln.split(" done (")[1].split(" runs")[0] for ln in lines] == \
        [f"{k}/4" for k in range(1, 5)]
    assert lines[-1].split(" done (")[1].startswith("4/4 runs, 32/32 trials")


def _files(run_dir: Path) -> dict[str, bytes]:
    return {n: (run_dir / n).read_bytes() for n in ("config.toml", "trials.csv",
                                                    "decisions.csv")}


@pytest.mark.slow
def test_every_combination_is_an_ordinary_run_directory(swept):
    _, out = swept
    assert sorted(p.name for p in out.iterdir()) == sorted([*RUNS, "comparison"])
    for name in RUNS:
        assert (out / name / "report" / "stats.json").is_file(), name
        assert (out / name / "checkpoints").is_dir(), name


@pytest.mark.slow
@pytest.mark.parametrize(("seed", "driver"), [("0", "mood"), ("1", "mood-blind")])
def test_each_run_equals_the_same_run_made_alone(swept, seed, driver):
    root, out = swept
    alone = root / f"alone-{seed}-{driver}"
    moodcross("run", "--config", str(root / "small.toml"), "--seed", seed, "--driver", driver,
              "--out", str(alone), "--workers", "2", "--quiet", "--no-report")
    assert _files(out / f"seed-{seed}__driver-{driver}") == _files(alone)


@pytest.mark.slow
def test_a_rerun_skips_finished_runs_and_gives_the_same_comparison(swept):
    root, out = swept
    manifests = {n: (out / n / "manifest.json").read_bytes() for n in RUNS}
    before = (out / "comparison" / "comparison.csv").read_bytes()
    # in this process: a rerun of finished runs starts no worker and no simulation
    assert main(["sweep", str(root / "sweep.toml"), "--out", str(out), "--quiet"]) == 0
    assert {n: (out / n / "manifest.json").read_bytes() for n in RUNS} == manifests
    assert (out / "comparison" / "comparison.csv").read_bytes() == before


@pytest.mark.slow
def test_comparison_has_one_row_per_run_with_both_verdicts(swept):
    _, out = swept
    with (out / "comparison" / "comparison.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["run"] for r in rows] == list(RUNS)
    assert [(r["seed"], r["driver.name"]) for r in rows] == [
        ("0", "mood"), ("0", "mood-blind"), ("1", "mood"), ("1", "mood-blind")]
    verdicts = {"reproduced", "not reproduced", "not testable here"}
    for r in rows:
        for i in range(1, 8):
            assert r[f"claim{i}_pooled"] in verdicts and r[f"claim{i}_participant"] in verdicts
    figures = {p.name for p in (out / "comparison").glob("*.png")}
    assert figures == {"gain_by_seed.png", "gain_by_driver_name.png"}
    assert "| seed-0__driver-mood |" in (out / "comparison" / "comparison.md").read_text()


@pytest.mark.slow
def test_compare_on_the_same_directories_gives_the_same_table(swept):
    root, out = swept
    again = root / "compared"
    assert main(["compare", *(str(out / n) for n in RUNS), "--out", str(again)]) == 0
    for name in ("comparison.csv", "comparison.md"):
        assert (again / name).read_bytes() == (out / "comparison" / name).read_bytes()


@pytest.mark.slow
def test_sweep_with_a_changed_base_refuses_to_mix_configurations(swept, tmp_path, capsys):
    root, out = swept
    write(tmp_path / "small.toml", SMALL.replace("trials_per_block = 2", "trials_per_block = 4"))
    sweep = write(tmp_path / "sweep.toml", SWEEP)
    assert main(["sweep", str(sweep), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "different configuration" in err and "trials_per_block" in err


@pytest.mark.slow
def test_a_finished_run_whose_input_file_changed_is_refused(tmp_path, capsys):
    import shutil

    from sumo_net.netbuild import NETWORKS_DIR

    for name in ("crossing.toml", "crossing.net.xml"):
        shutil.copy(NETWORKS_DIR / "crossing" / name, tmp_path / name)
    write(tmp_path / "small.toml", SMALL.replace("participants = 2", "participants = 1"))
    sweep = write(tmp_path / "sweep.toml",
                  'base = "small.toml"\n[axes]\nnetwork = ["crossing.toml"]\n')
    out = tmp_path / "out"
    assert main(["sweep", str(sweep), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    spec = tmp_path / "crossing.toml"
    spec.write_text(spec.read_text().replace("timeout_penalty = 100.0", "timeout_penalty = 90.0"))
    capsys.readouterr()
    assert main(["sweep", str(sweep), "--out", str(out), "--quiet", "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "crossing.toml: changed since the run started" in err


# -- the sweep file ------------------------------------------------------------------------


def test_ranges_aliases_and_dotted_keys(tmp_path):
    write(tmp_path / "small.toml", SMALL)
    sweep = write(tmp_path / "s.toml", 'base = "small.toml"\n[axes]\nseeds = { from = 3, to = 7,'
                  ' step = 2 }\n"agent.learning_rate" = { from = 0.1, to = 0.3, step = 0.1 }\n'
                  '"driver.params.x" = [1]\n')
    combos = load_sweep(sweep)
    assert [c.config.seed for c in combos] == [3, 3, 3, 5, 5, 5, 7, 7, 7]
    assert [c.config.agent.learning_rate for c in combos[:3]] == [0.1, 0.2, 0.3]
    assert all(dict(c.config.driver.params) == {"x": 1} for c in combos)
    assert all(c.config.participants == 2 for c in combos)
    assert combos[0].name == "seed-3__agent.learning_rate-0.1__driver.params.x-1"


def test_run_names_stay_unique_when_short_labels_collide(tmp_path):
    spec = tmp_path / "nets" / "crossing.toml"
    sweep = write(tmp_path / "s.toml", f'[axes]\nnetwork = ["crossing", "{spec}"]\n'
                  'participants = [2]\n')
    combos = load_sweep(sweep)
    assert combos[1].config.network.spec == str(spec)
    names = [c.name for c in combos]
    assert len(set(names)) == 2 and names[0] == "network-crossing__participants-2"
    other = write(tmp_path / "o.toml", '[axes]\nnetwork = ["nets/a.toml", "b/crossing.toml"]\n')
    assert [c.name for c in load_sweep(other)] == ["network-a", "network-crossing"]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[axes]\n", "needs an [axes] table"),
        ("seeds = [1]\n[axes]\nseed = [1]\n", "unknown key 'seeds'"),
        ("[axes]\nseed = []\n", "non-empty list"),
        ("[axes]\nseed = [1, 1]\n", "repeats a value"),
        ("[axes]\nseed = { from = 3, to = 1 }\n", "to >= from"),
        ("[axes]\nseed = { from = 0, upto = 1 }\n", "unknown 'upto'"),
        ("[axes]\nseed = [1]\nseeds = [2]\n", "given twice"),
        ("[axes]\n\"agent.learnin_rate\" = [0.1]\n", "unknown key 'agent.learnin_rate'"),
        ("[axes]\nparticipants = [0]\n", "'participants' must be >= 1"),
        ('base = "missing.toml"\n[axes]\nseed = [1]\n', "no such configuration file"),
    ],
)
def test_bad_sweep_files_name_the_problem(tmp_path, text, message):
    sweep = write(tmp_path / "bad.toml", text)
    with pytest.raises(Exception, match=message.replace("[", r"\[")) as info:
        load_sweep(sweep)
    assert isinstance(info.value, SweepError) or "config" in type(info.value).__name__.lower()


def test_bad_sweep_file_is_one_line_and_exit_2(tmp_path, capsys):
    sweep = write(tmp_path / "bad.toml", "[axes]\nseed = [1, 1]\n")
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "repeats a value" in err and not (tmp_path / "o").exists()


def test_compare_of_a_missing_directory_is_one_line(tmp_path, capsys):
    assert main(["compare", str(tmp_path / "nope"), "--out", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nope" in err


@pytest.mark.slow
def test_ray_backend_gives_the_same_runs(swept, tmp_path):
    pytest.importorskip("ray")
    root, out = swept
    write(tmp_path / "small.toml", SMALL)
    sweep = write(tmp_path / "s.toml", 'base = "small.toml"\n[axes]\nseed = [1]\n'
                  'driver = ["mood-blind"]\n')
    moodcross("sweep", str(sweep), "--out", str(tmp_path / "ray"), "--backend", "ray",
              "--workers", "2", "--quiet")
    name = "seed-1__driver-mood-blind"
    assert _files(tmp_path / "ray" / name) == _files(out / name)


def _started_sweep(root: Path, out: Path) -> subprocess.Popen:
    """The module's sweep, in a session of its own, once both lanes have written a trial."""
    proc = subprocess.Popen([sys.executable, "-m", "moodcross.cli", "sweep",
                             str(root / "sweep.toml"), "--out", str(out), "--workers", "2",
                             "--quiet"], start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120  # a hang guard, not a speed bound
    while len(list(out.glob("*/parts/p000.trials.csv"))) < 2:
        assert proc.poll() is None, proc.stderr.read()
        assert time.monotonic() < deadline
        time.sleep(0.01)
    return proc


@pytest.mark.slow
@pytest.mark.parametrize(("sig", "to_group"), [(signal.SIGINT, True), (signal.SIGTERM, False)])
def test_a_signal_stops_every_lane_and_the_rerun_is_identical(swept, tmp_path, sig, to_group):
    root, whole = swept
    out = tmp_path / "out"
    proc = _started_sweep(root, out)
    below = descendants(proc.pid)
    (os.killpg if to_group else os.kill)(proc.pid, sig)  # Ctrl-C reaches the sweep's group
    proc.wait(timeout=120)
    err = proc.stderr.read()
    assert proc.returncode == 128 + sig, err
    assert f"interrupted by {signal.Signals(sig).name}" in err and "Traceback" not in err
    assert "the same `moodcross sweep` command continues" in err.splitlines()[-1]
    time.sleep(0.2)
    assert not alive(below)
    statuses = {json.loads((d / "manifest.json").read_text())["status"]
                for d in out.iterdir() if (d / "manifest.json").exists()}
    assert "interrupted" in statuses and statuses <= {"interrupted", "finished"}
    moodcross("sweep", str(root / "sweep.toml"), "--out", str(out), "--workers", "2",
              "--quiet")
    for name in RUNS:
        assert _files(out / name) == _files(whole / name), name


@pytest.mark.slow
def test_lanes_die_with_a_killed_sweep(swept, tmp_path):
    root, _ = swept
    proc = _started_sweep(root, tmp_path / "out")
    below = descendants(proc.pid)
    assert len(below) >= 4  # two lanes, each with its worker
    proc.kill()
    proc.wait()
    deadline = time.monotonic() + 60  # a hang guard
    while alive(below) and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not alive(below)


@pytest.mark.slow
def test_a_failing_run_is_one_line_naming_it_and_the_others_finish(tmp_path):
    write(tmp_path / "small.toml", SMALL)
    # a driver name is looked up when its run starts, in its lane
    sweep = write(tmp_path / "sweep.toml", 'base = "small.toml"\n[axes]\n'
                  'driver = ["mood", "no_such_driver"]\n')
    proc = moodcross("sweep", str(sweep), "--out", str(tmp_path / "out"), "--workers", "2",
                     "--quiet", check=False)
    assert proc.returncode == 2, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("moodcross: error: run driver-no_such_driver: unknown driver "
                           "'no_such_driver'"), last
    assert "Traceback" not in proc.stderr
    good = json.loads((tmp_path / "out" / "driver-mood" / "manifest.json").read_text())
    assert good["status"] == "finished"
