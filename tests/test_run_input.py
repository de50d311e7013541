"""moodcross.run_input: `moodcross run`'s flags read as a configuration and run settings, and
the checks of the study's network, driver and size, all before torch is imported."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import pytest

from drivers.base import DriverError
from moodcross.cli import build_parser
from moodcross.config import ConfigError
from moodcross.run_input import MAX_TRIALS, check_study, settings_from_cli
from sumo_net.errors import NetworkError
from sumo_net.netbuild import NETWORKS_DIR

NET = NETWORKS_DIR / "crossing" / "crossing.net.xml"
SPEC = f'net = "{NET}"\n[av]\nroute = ["W2C", "C2E"]\n[human]\nroute = ["S2C", "C2N"]\n'


def flags(*argv: str) -> argparse.Namespace:
    args = build_parser().parse_args(["run", *argv])
    args.argv = ["moodcross", "run", *argv]
    return args


def test_the_flags_go_on_top_of_the_config_file(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "study.toml").write_text("participants = 3\nseed = 4\n")
    config, settings = settings_from_cli(flags("--config", "study.toml", "--seed", "9",
                                               "--driver", "mood-blind", "--workers", "2",
                                               "--out", "run", "--quiet"))
    assert (config.participants, config.seed, config.driver.name) == (3, 9, "mood-blind")
    assert settings.workers == 2 and settings.out == Path("run") and settings.quiet
    assert settings.config_file == Path("study.toml") and not settings.resume
    assert settings.command[:3] == ("moodcross", "run", "--config")
    config, settings = settings_from_cli(flags())
    assert config.participants == 22 and settings.out is None and settings.workers == 0


def test_a_resume_without_a_config_reads_the_run_directorys_own(tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    (out / "config.toml").write_text("participants = 5\nseed = 8\n")
    config, settings = settings_from_cli(flags("--out", str(out), "--resume"))
    assert (config.participants, config.seed) == (5, 8) and settings.resume
    # without --resume the run directory's file is not read
    assert settings_from_cli(flags("--out", str(out)))[0].participants == 22


def test_a_driver_param_file_is_resolved_and_a_flag_overrides_it(tmp_path: Path,
                                                                 monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "drive.csv").write_text("time,speed\n0,1\n0.1,1\n")
    (tmp_path / "driver.toml").write_text("[driver.params]\ncruise_share_mean = 0.7\n"
                                          "gap_mean = 2.5\n")
    config, _ = settings_from_cli(flags("--driver-params", "driver.toml", "--driver-param",
                                        "gap_mean=3"))
    assert dict(config.driver.params) == {"cruise_share_mean": 0.7, "gap_mean": "3"}
    config, _ = settings_from_cli(flags("--driver", "replay", "--driver-param", "file=drive.csv"))
    assert dict(config.driver.params) == {"file": str(tmp_path / "drive.csv")}


@pytest.mark.parametrize(("argv", "message"), [
    (["--participants", "0"], "'participants' must be >= 1 (got 0)"),
    (["--config", "typo.toml"], "unknown key 'particpants'"),
    (["--config", "gone.toml"], "gone.toml: no such configuration file"),
    (["--out", " "], "--out must name a folder (got an empty string)"),
    (["--resume"], "--resume needs --out RUN_DIR"),
    (["--workers", "0"], "--workers must be in [1, 1024] (got 0)"),
    (["--driver-param", "cruise"], "--driver-param must be KEY=VALUE (got 'cruise')"),
    (["--net", "nowhere.toml"], "nowhere.toml: file not found"),
    (["--junction", "C", "--av-route", "W2C"], "give --junction or --av-route/--human-route"),
    (["--driver", "mod"], "unknown driver 'mod'; did you mean 'mood'"),
    (["--driver-param", "cruise_sped=3"], "unknown parameter 'cruise_sped'"),
    (["--net", "edge.toml"], "edge 'NOPE' does not exist in the net"),
    (["--driver", "replay", "--driver-param", "file=coarse.csv"],
     "time step 0.2 s does not match the simulation step 0.1 s"),
    (["--participants", "10000"], f"more than the limit of {MAX_TRIALS:,}"),
])
def test_each_mistake_is_a_user_error_naming_it(tmp_path: Path, monkeypatch, argv: list[str],
                                                message: str) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "typo.toml").write_text("particpants = 3\n")
    (tmp_path / "edge.toml").write_text(SPEC.replace('"S2C", "C2N"', '"S2C", "NOPE"'))
    (tmp_path / "coarse.csv").write_text("time,speed\n0,1\n0.2,1\n0.4,1\n")
    with pytest.raises((ConfigError, NetworkError, DriverError)) as info:
        check_study(*settings_from_cli(flags(*argv)))
    assert message in str(info.value)


def test_the_checked_network_is_the_one_asked_for(tmp_path: Path) -> None:
    (tmp_path / "spec.toml").write_text(SPEC)
    config, settings = settings_from_cli(flags("--net", str(tmp_path / "spec.toml")))
    spec = check_study(config, settings).spec
    assert spec.av.route == ("W2C", "C2E") and spec.human.route == ("S2C", "C2N")
    assert check_study(*settings_from_cli(flags("--net", "crossing-v1"))).spec.name \
        == "crossing-v1"


def test_the_driver_is_resolved_once_into_the_factory_its_name_names() -> None:
    from drivers.mood import make_mood_driver
    from drivers.registry import load_driver

    checked = check_study(*settings_from_cli(flags("--driver", "mood-blind")))
    assert checked.driver is load_driver("mood-blind")
    assert check_study(*settings_from_cli(flags())).driver is make_mood_driver


# Each case in a process of its own would pay an interpreter's start-up; one process runs
# them all through main() and reports, after each, whether torch or libsumo was imported.
_WRAPPER = """
import json, sys
from moodcross.cli import main
for argv in json.loads(sys.argv[1]):
    code = main(argv)
    print(json.dumps([code, [m for m in ("torch", "libsumo") if m in sys.modules]]), flush=True)
"""


def test_a_mistake_fails_in_one_line_before_torch_or_libsumo_is_imported(tmp_path: Path) -> None:
    (tmp_path / "edge.toml").write_text(SPEC.replace('"S2C", "C2N"', '"S2C", "NOPE"'))
    cases = {"--participants=0": "'participants' must be >= 1 (got 0)",
             "--net=edge.toml": "edge 'NOPE' does not exist in the net",
             "--driver=mod": "unknown driver 'mod'; did you mean 'mood'",
             "--driver-param=gap_mean=-1": "'gap_mean'"}
    argvs = [["run", "--out", "run", "--quiet", flag] for flag in cases]
    proc = subprocess.run([sys.executable, "-c", _WRAPPER, json.dumps(argvs)], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)  # a hang guard only
    assert [json.loads(line) for line in proc.stdout.splitlines()] == [[2, []]] * len(cases), \
        proc.stderr
    errors = proc.stderr.splitlines()
    assert len(errors) == len(cases) and "Traceback" not in proc.stderr
    for line, message in zip(errors, cases.values(), strict=True):
        assert line.startswith("moodcross: error: ") and message in line, line
    assert not (tmp_path / "run").exists()
