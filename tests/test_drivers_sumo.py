"""The sumo baseline driver always hands the wheel to SUMO."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.base import SUMO_DRIVES, CommandKind, DriverError, DriverView, Mood
from drivers.sumo_driver import make_sumo_driver


def test_always_sumo_drives_and_takes_no_parameters():
    d = make_sumo_driver({}, np.random.default_rng(0))
    d.reset(mood=Mood.SAD, rng=np.random.default_rng(0))
    v = DriverView(1.0, 0.1, -50.0, 5.0, -20.0, 14.0, 160.0, 50.0, -7.0, 6.1, False, False, 16.67)
    assert d.act(v) is SUMO_DRIVES and SUMO_DRIVES.kind is CommandKind.SUMO
    with pytest.raises(DriverError, match="unknown parameter 'speed' for driver 'sumo'"):
        make_sumo_driver({"speed": 3}, np.random.default_rng(0))
