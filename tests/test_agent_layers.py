"""The layer rule: av_agent imports torch and numpy, nothing of the project, never SUMO;
importing it or building a learner leaves torch's thread count alone; the benchmark runs."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN = ("sumo_net", "drivers", "moodcross", "libsumo", "traci", "sumolib", "gymnasium")


def test_av_agent_imports_nothing_of_the_project_and_leaves_threads_alone() -> None:
    code = ("import sys, torch; n = torch.get_num_threads(); import av_agent, av_agent.bench; "
            "av_agent.LearnerPair(av_agent.AgentConfig(), 0); "
            "print(n == torch.get_num_threads()); print(' '.join(sorted(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT).stdout.splitlines()
    assert out[0] == "True"
    loaded = {name.split(".")[0] for name in out[1].split()}
    assert not loaded & set(FORBIDDEN), loaded & set(FORBIDDEN)


def test_the_compiled_kernel_learns_acts_and_saves_without_torch(tmp_path) -> None:
    code = ("import sys, numpy as np, av_agent; "
            "pair = av_agent.LearnerPair(av_agent.AgentConfig(), 0); "
            "[pair.add_trial(np.ones((3, 9), np.float32), np.array([0, 1, 2]), -5.0) "
            "for _ in range(5)]; pair.train(); "
            "pair.greedy(np.ones(9, np.float32), 'aware'); "
            f"pair.save({str(tmp_path / 'agent.pt')!r}); print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT).stdout
    assert out.strip() == "False"


def test_a_study_imports_torch_in_no_process(tmp_path) -> None:
    """Neither the command nor its workers (the import log covers every process)."""
    run = subprocess.run(
        [sys.executable, "-c", "from moodcross.cli import main; raise SystemExit(main())",
         "run", "--participants", "2", "--workers", "2", "--out", str(tmp_path / "run"),
         "--quiet", "--no-report"], capture_output=True, text=True, cwd=tmp_path,
        env={**os.environ, "PYTHONPROFILEIMPORTTIME": "1"})
    assert run.returncode == 0, run.stderr[-2000:]
    imported = {line.rsplit("|", 1)[-1].strip() for line in run.stderr.splitlines()
                if line.startswith("import time:")}
    assert {"av_agent.memory", "libsumo"} <= imported  # the log holds the workers' imports
    assert not {name for name in imported if name.split(".")[0] == "torch"}
    assert len(list((tmp_path / "run" / "checkpoints").glob("p*.pt"))) == 2


@pytest.mark.slow
def test_benchmark_quick_run_prints_the_json_last(tmp_path) -> None:
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "bench_agent.py"), "--quick"],
                         capture_output=True, text=True, check=True, cwd=tmp_path).stdout
    result = json.loads(out.strip().splitlines()[-1])
    assert set(result) == {"target", "us_per_step", "torch_us_per_step", "plain_us_per_step",
                           "speedup", "torch_speedup", "compiled_over_torch",
                           "participant_train_s"}
    assert result["target"] == "q"
    # figures only: the speed-up is the benchmark's finding, not something a test can bound
    assert result["speedup"] > 0.0 and result["participant_train_s"] > 0.0


@pytest.mark.slow
def test_the_study_benchmark_compares_against_a_git_revision(tmp_path) -> None:
    # two participants, one worker: the printed figures and the JSON, not a speed
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "bench_study.py"),
                          "--participants", "2", "--workers", "1", "--against", "HEAD"],
                         capture_output=True, text=True, check=True, cwd=tmp_path).stdout
    result = json.loads(out.strip().splitlines()[-1])
    assert {"machine", "reference_s", "wall_s", "peak_rss_mb", "against", "against_wall_s",
            "speedup"} <= set(result)
    assert result["against"] == "HEAD" and result["speedup"] > 0.0
    assert 0 < result["peak_rss_mb"] < 10_000
