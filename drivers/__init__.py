"""Human-driver plugins: the contract (`drivers.base`) and the built-in drivers."""

from drivers.base import (
    BRAKE,
    SUMO_DRIVES,
    CommandKind,
    Driver,
    DriverCommand,
    DriverError,
    DriverFactory,
    DriverView,
    Mood,
)

__all__ = [
    "BRAKE",
    "SUMO_DRIVES",
    "CommandKind",
    "Driver",
    "DriverCommand",
    "DriverError",
    "DriverFactory",
    "DriverView",
    "Mood",
]
