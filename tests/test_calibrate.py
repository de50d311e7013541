"""Calibration on declared targets: the targets file's rules, the quantities, the search
(recovering a known world), and the files `moodcross run` takes as they are."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from moodcross.calibrate import calibrate, measure, session_minutes, write_outputs
from moodcross.cli import main
from moodcross.targets import TargetsError, load_targets
from sumo_net.netbuild import NETWORKS_DIR
from sumo_net.spec import load_network

NET = NETWORKS_DIR / "crossing" / "crossing.net.xml"
SOURCE = 'source = "a sentence of the paper"'


def spec_file(tmp_path: Path, av_start: float, name: str = "world.toml") -> Path:
    path = tmp_path / name
    path.write_text(f'net = "{NET}"\n[av]\nroute = ["W2C", "C2E"]\nstart = {av_start}\n'
                    'finish = 125.0\n[human]\nroute = ["S2C", "C2N"]\nstart = 80.0\n'
                    'finish = 110.0\n')
    return path


def targets_file(tmp_path: Path, network: Path, body: str, free: str,
                 extra: str = "") -> Path:
    path = tmp_path / "targets.toml"
    path.write_text(f'network = "{network}"\nseed = 3\nevaluations = 30\n{extra}\n'
                    "[sample]\nparticipants = 2\nexplore_trials = 4\nexploit_trials = 2\n"
                    f"{body}\n[free]\n{free}\n")
    return path


def test_session_minutes_is_the_papers_arithmetic() -> None:
    # 3 min practice + (192 + 16) x 3 s of pauses + 192 trials of 5.2 s = 30 minutes
    assert session_minutes(5.2, 5.2) == pytest.approx(3 + 208 * 3 / 60 + 192 * 5.2 / 60)
    assert 29.9 < session_minutes(5.2, 5.2) < 30.1


@pytest.mark.parametrize(("body", "free", "message"), [
    (f"[targets.av_gain]\nband = [0, 1]\n{SOURCE}", '"human.start" = [40, 70]',
     "target 'av_gain' is a finding of the study"),
    (f"[targets.crash_rate]\nband = [0, 1]\n{SOURCE}", '"human.start" = [40, 70]',
     "is a finding of the study"),
    (f"[targets.contest_shar]\nband = [0, 1]\n{SOURCE}", '"human.start" = [40, 70]',
     "unknown target 'contest_shar'; did you mean 'contest_share'?"),
    (f"[targets.contest_share]\nband = [0.8, 0.2]\n{SOURCE}", '"human.start" = [40, 70]',
     "band' [0.8, 0.2] is impossible"),
    (f"[targets.contest_share]\nband = [1.5, 2]\n{SOURCE}", '"human.start" = [40, 70]',
     "is impossible: contest_share lies in [0, 1]"),
    (f"[targets.contest_share]\nband = [0, 1]\nwant = 2\n{SOURCE}", '"human.start" = [40, 70]',
     "'targets.contest_share.want' must be a number inside its band"),
    ("[targets.contest_share]\nband = [0, 1]", '"human.start" = [40, 70]',
     "'targets.contest_share.source' must quote where it comes from"),
    (f"[targets.contest_share]\nband = [0, 1]\n{SOURCE}", '"human.stat" = [40, 70]',
     "unknown free parameter 'human.stat'; did you mean 'human.start'?"),
    (f"[targets.contest_share]\nband = [0, 1]\n{SOURCE}", '"driver.mood_gap_effect" = [0, 1]',
     "is the music's effect"),
    (f"[targets.contest_share]\nband = [0, 1]\n{SOURCE}", '"driver.music_effect" = [0, 1]',
     "is the music's effect"),
    (f"[targets.contest_share]\nband = [0, 1]\n{SOURCE}", '"human.start" = [70, 40]',
     "'free.human.start' must be [low, high] with low < high"),
])
def test_a_bad_targets_file_is_one_clear_error(tmp_path, capsys, body, free, message) -> None:
    path = targets_file(tmp_path, spec_file(tmp_path, 50.0), body, free)
    with pytest.raises(TargetsError, match=message.replace("[", r"\[").replace("(", r"\(")):
        load_targets(path)
    assert main(["calibrate", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_the_shipped_paper_targets_load_and_name_no_finding() -> None:
    targets = load_targets(Path(__file__).parents[1] / "moodcross" / "paper_targets.toml")
    assert {t.name for t in targets.targets} == {"session_minutes", "contest_share",
                                                 "sad_minus_happy_speed", "crash_possible"}
    assert all(t.source for t in targets.targets)
    assert not any("effect" in key for key in targets.free)


def test_the_quantities_follow_the_world(tmp_path) -> None:
    targets = load_targets(targets_file(
        tmp_path, spec_file(tmp_path, 50.0),
        f"[targets.session_minutes]\nband = [0, 100]\n{SOURCE}", '"av.start" = [20, 75]'))
    near, far = (measure(load_network(spec_file(tmp_path, s, f"w{s}.toml")), "mood", {},
                         targets) for s in (70.0, 20.0))
    # a longer drive for the AV: a longer session; every quantity is in its range
    assert far["session_minutes"] > near["session_minutes"]
    for q in (near, far):
        assert 0.0 <= q["contest_share"] <= 1.0 and q["crash_possible"] in (0.0, 1.0)
    again = measure(load_network(spec_file(tmp_path, 70.0, "w70.toml")), "mood", {}, targets)
    assert again == near  # common random numbers: the same sample every time


@pytest.mark.slow
def test_calibration_recovers_a_known_world_and_writes_files_run_takes(tmp_path, capsys) -> None:
    truth = measure(load_network(spec_file(tmp_path, 55.0, "truth.toml")), "mood", {},
                    load_targets(targets_file(tmp_path, spec_file(tmp_path, 55.0),
                                              f"[targets.session_minutes]\nband = [0, 200]\n"
                                              f"{SOURCE}", '"av.start" = [20, 75]')))
    want = truth["session_minutes"]
    body = (f"[targets.session_minutes]\nwant = {want}\nband = [{want - 0.5}, {want + 0.5}]\n"
            f"{SOURCE}")
    path = targets_file(tmp_path, spec_file(tmp_path, 30.0), body, '"av.start" = [20, 75]')
    targets = load_targets(path)
    result = calibrate(targets)
    assert abs(result.values["av.start"] - 55.0) < 5.0, result.values
    assert abs(result.achieved["session_minutes"] - want) < 0.5
    assert calibrate(targets).values == result.values  # deterministic for a seed
    write_outputs(tmp_path / "cal", targets, result)
    spec = load_network(tmp_path / "cal" / "network.toml")
    assert spec.av.start == pytest.approx(round(result.values["av.start"], 4))
    record = json.loads((tmp_path / "cal" / "calibration.json").read_text())
    assert record["targets"][0]["name"] == "session_minutes" and record["targets"][0]["ok"]
    study = tmp_path / "cal" / "study.toml"
    study.write_text("participants = 1\nblocks = 2\ntrials_per_block = 2\nexplore_blocks = 1\n"
                     + study.read_text())
    assert main(["run", "--config", str(study), "--out", str(tmp_path / "run"), "--quiet",
                 "--no-report", "--workers", "1"]) == 0
    config = (tmp_path / "run" / "config.toml").read_text()
    assert 'source = "calibration"' in config and "network.toml" in config
