"""The SUMO baseline: the human car is driven by SUMO's own car-following and right-of-way
model; every step returns `SUMO_DRIVES` and the world hands the wheel to SUMO."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from drivers.base import SUMO_DRIVES, DriverCommand, DriverView, Mood
from drivers.params import parse_params


class SumoDriver:
    """Lets SUMO drive; ignores the music."""

    __slots__ = ()

    def reset(self, *, mood: Mood, rng: np.random.Generator) -> None:
        Mood.parse(mood)

    def act(self, view: DriverView) -> DriverCommand:
        return SUMO_DRIVES


@dataclass(frozen=True)
class SumoParams:
    """The sumo driver takes no parameters."""


def make_sumo_driver(params: Mapping[str, Any], rng: np.random.Generator) -> SumoDriver:
    """SUMO's own driver model (car-following and right of way); music has no effect."""
    parse_params(SumoParams, params, driver="sumo")
    return SumoDriver()
