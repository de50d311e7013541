"""Fig. 6/7/9 panels: an action whose shares stay small (BRAKE at 0-3%) gets its own y scale,
so its bars and intervals can be read; the others keep the 0-100% axis."""

from __future__ import annotations

import copy

from moodcross.analysis.figures import OWN_SCALE_BELOW, fig6, own_scale
from moodcross.analysis.load import load_run
from moodcross.analysis.study import analyse
from moodcross.analysis.synth import write_synthetic_run


def test_small_shares_get_their_own_scale_and_large_ones_keep_0_to_100(tmp_path):
    stats = analyse(load_run(write_synthetic_run(tmp_path / "run", participants=3, seed=1)))
    freq = stats["actions"]
    for m in ("unaware", "aware"):  # BRAKE at 1-3% with narrow intervals, as under `q`
        for d in ("happy", "sad"):
            freq["share_ci"][m][d]["BRAKE"] = [0.005, 0.03]
            freq["shares"][m][d]["BRAKE"] = 0.015
    assert own_scale(freq, "BRAKE") and not own_scale(freq, "SLOW")
    panels = fig6(stats).axes
    slow, brake = panels[0], panels[2]
    assert slow.get_ylim()[1] == 112
    assert 3.0 < brake.get_ylim()[1] < OWN_SCALE_BELOW
    assert brake.get_title().endswith("(own scale)")
    wide = copy.deepcopy(stats)
    wide["actions"]["share_ci"]["aware"]["sad"]["BRAKE"] = [0.1, 0.25]
    assert fig6(wide).axes[2].get_ylim()[1] == 112
