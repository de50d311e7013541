"""The processes below a process, read from /proc (Linux): for the tests that stop runs and
sweeps and check that nothing is left behind."""

from __future__ import annotations

from pathlib import Path


def _stat(pid: int | str) -> list[str]:
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()


def parents() -> dict[int, int]:
    """pid -> parent pid of every process now."""
    found = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                found[int(entry.name)] = int(_stat(entry.name)[1])
            except OSError:
                continue
    return found


def children(pid: int) -> set[int]:
    return {c for c, p in parents().items() if p == pid}


def descendants(pid: int) -> set[int]:
    """Every process below `pid`, however deep."""
    tree = parents()
    found, frontier = set(), {pid}
    while frontier:
        frontier = {c for c, p in tree.items() if p in frontier} - found
        found |= frontier
    return found


def alive(pids: set[int]) -> set[int]:
    """The ones still running (not gone, not a zombie)."""
    left = set()
    for pid in pids:
        try:
            if _stat(pid)[0] != "Z":
                left.add(pid)
        except OSError:
            continue
    return left
