"""Reading a user's input file: only a regular file and only up to a size, so a named pipe
cannot block a run forever and /dev/zero cannot exhaust the memory.

Kept here, beside the driver contract, because every package of the project may import
`drivers` (a driver package depends on nothing else)."""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Any

MIB = 1 << 20
TEXT_LIMIT = 16 * MIB
"""A configuration, spec, sweep file: far more than any real one."""
DATA_LIMIT = 256 * MIB
"""A replay or key-timeline CSV: hours of 0.1 s rows."""


def file_problem(path: Path | str, limit: int | None = TEXT_LIMIT) -> str | None:
    """Why `path` must not be read (a pipe, a device, too large), or None. A missing file or
    a folder gives None: each caller words those itself."""
    try:
        info = os.stat(path)  # stat never blocks on a FIFO, unlike open()
    except OSError:
        return None
    if stat.S_ISDIR(info.st_mode):
        return None
    if not stat.S_ISREG(info.st_mode):
        kind = "a named pipe" if stat.S_ISFIFO(info.st_mode) else \
            "a device" if stat.S_ISCHR(info.st_mode) or stat.S_ISBLK(info.st_mode) else \
            "a socket" if stat.S_ISSOCK(info.st_mode) else "a special file"
        return f"is {kind}, not a regular file"
    if limit is not None and info.st_size > limit:
        return f"is {info.st_size / MIB:.0f} MiB, more than the {limit // MIB} MiB limit"
    return None


def read_toml(path: Path, kind: str, error: type[Exception]) -> dict[str, Any]:
    """A user's TOML file as a table; every way it cannot be read is one `error` naming the
    file and the `kind` of file it should be ("targets file", ...)."""
    import tomllib

    problem = file_problem(path)
    if problem:
        raise error(f"{path}: not a readable {kind}: it {problem}")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise error(f"{path}: no such {kind}") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise error(f"{path}: not a readable {kind}: {exc}") from None
    except RecursionError:
        raise error(f"{path}: not a readable {kind}: nested too deeply") from None
