"""`moodcross view`: a recorded trial in sumo-gui through TraCI, its screenshot taken under a
virtual display (Xvfb; .ci/run installs Debian's xvfb), and one line without a display."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from moodcross.cli import main
from tests.conftest import small_run


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    return small_run(tmp_path_factory.mktemp("view"), participants=1)


def test_without_a_display_it_says_what_is_missing(run, tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    done = subprocess.run([sys.executable, "-m", "moodcross.cli", "view", str(run),
                           "--participant", "0", "--trial", "2", "--screenshot",
                           str(tmp_path / "x.png")], capture_output=True, text=True, env=env)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "no display for sumo-gui" in lines[0] and "xvfb-run" in lines[0]
    assert not (tmp_path / "x.png").exists()


def test_an_unrecorded_trial_is_refused_before_sumo_gui(run, capsys):
    assert main(["view", str(run), "--participant", "0", "--trial", "9"]) == 2
    assert "trial 9 is not recorded" in capsys.readouterr().err


@pytest.fixture
def display():
    """A virtual X display for the test's subprocesses (Xvfb picks a free number)."""
    if shutil.which("Xvfb") is None:
        pytest.skip("needs Xvfb (Debian: apt-get install xvfb; .ci/run installs it)")
    read, write = os.pipe()
    proc = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", "1280x1024x24",
                             "-nolisten", "tcp"], pass_fds=(write,),
                            stderr=subprocess.DEVNULL)
    os.close(write)
    with os.fdopen(read) as fh:
        number = fh.readline().strip()
    try:
        yield f":{number}"
    finally:
        proc.terminate()
        proc.wait()


@pytest.mark.slow
def test_screenshot_of_a_trial_shows_both_cars(run, tmp_path, display):
    shot = tmp_path / "trial.png"
    done = subprocess.run([sys.executable, "-m", "moodcross.cli", "view", str(run),
                           "--participant", "0", "--trial", "2", "--screenshot", str(shot)],
                          capture_output=True, text=True,
                          env={**os.environ, "DISPLAY": display})
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == f"screenshot written to {shot}"
    pixels = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    r, g, b = pixels[..., 0], pixels[..., 1], pixels[..., 2]
    blue = (b > 200) & (r < 60) & (g < 60)  # the AV (0, 0, 255)
    red = (r > 240) & (g < 40) & (b < 40)  # the human car (255, 0, 0)
    assert blue.sum() > 20 and red.sum() > 20, (blue.sum(), red.sum())
    ys, xs = np.nonzero(blue)
    yr, xr = np.nonzero(red)
    assert abs(xs.mean() - xr.mean()) + abs(ys.mean() - yr.mean()) > 5  # two cars, two places
