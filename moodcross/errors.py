"""The study application's errors.

`MoodcrossError` means the user asked for something the study cannot do (a bad setting, a
missing file, a resume with a different configuration). The CLI prints its message as one
line and exits with code 2; anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import errno
import sys

# Each package's one error class, looked up only if that package was imported: an error
# class of a module that never loaded cannot have been raised, and check-net should not pay
# for importing torch or matplotlib. Nothing heavy is imported at module level either, so a
# Ctrl-C in the first moments already meets main()'s handler.
_ERROR_CLASSES = (("sumo_net.errors", "NetworkError"), ("drivers.base", "DriverError"),
                  ("av_agent", "AgentError"), ("moodcross.errors", "MoodcrossError"),
                  ("moodcross.analysis.report", "ReportError"))
DISK_ERRORS = (errno.ENOSPC, errno.EDQUOT, errno.EROFS)
"""The disk, not the code: one line, no traceback."""


class MoodcrossError(Exception):
    """A user mistake in the study application; the message is the whole explanation."""


class ConfigError(MoodcrossError):
    """A study configuration (TOML file, CLI override or constructor call) is invalid."""


def is_user_error(exc: BaseException) -> bool:
    """An error of the user's input (any package's error class): one line, no traceback."""
    classes: list[type[BaseException]] = []
    for module, name in _ERROR_CLASSES:
        found = getattr(sys.modules.get(module), name, None)
        if isinstance(found, type):
            classes.append(found)
    return isinstance(exc, tuple(classes))
