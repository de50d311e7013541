"""Shared fixtures. libsumo runs one simulation per process, so every test that needs a world
gets it from `make_world`, which closes it again at teardown."""

from __future__ import annotations

import subprocess
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from sumo_net.netbuild import netconvert_binary
from sumo_net.spec import NetworkSpec, load_network
from sumo_net.world import World, open_world


@pytest.fixture(scope="session")
def crossing() -> NetworkSpec:
    """The 160 m world of moodcross 0.1 (whole routes, FAST 14 m/s): the world's mechanics are
    tested on one fixed geometry, whatever the calibrated default's starts and speeds are."""
    return load_network("crossing-v1")


@pytest.fixture
def make_world() -> Iterator[Callable[[NetworkSpec], World]]:
    opened: list[World] = []

    def make(spec: NetworkSpec) -> World:
        world = World(spec)
        opened.append(world)
        return world

    yield make
    for world in opened:
        world.close()


@pytest.fixture
def one_torch_thread() -> Iterator[None]:
    """Bit-identical training needs one torch thread (as each study worker runs)."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture
def no_world_left_open() -> Iterator[None]:
    """Close whatever world a test (through an env) left open in this process."""
    yield
    world = open_world()
    if world is not None:
        world.close()


def write_net(folder: Path, nodes: str, edges: str, *extra: str, name: str = "x") -> Path:
    """Build a .net.xml from inline plain-XML node and edge definitions."""
    nod = folder / f"{name}.nod.xml"
    edg = folder / f"{name}.edg.xml"
    nod.write_text(f"<nodes>\n{nodes}\n</nodes>\n")
    edg.write_text(f"<edges>\n{edges}\n</edges>\n")
    net = folder / f"{name}.net.xml"
    subprocess.run([netconvert_binary(), "-n", str(nod), "-e", str(edg), "-o", str(net),
                    "--no-turnarounds", "true", "--no-warnings", "true", *extra],
                   check=True, capture_output=True)
    return net


def write_spec(folder: Path, net: Path, av: str, human: str, extra: str = "",
               name: str = "x") -> Path:
    spec = folder / f"{name}.toml"
    spec.write_text(f'net = "{net.name}"\n{extra}\n[av]\nroute = {av}\n[human]\nroute = {human}\n')
    return spec


def small_run(root: Path, participants: int) -> Path:
    """A finished 4-trial-per-participant run in `root/run`, made as a user would."""
    from moodcross.cli import main

    (root / "small.toml").write_text(f"participants = {participants}\nblocks = 2\n"
                                     "trials_per_block = 2\nexplore_blocks = 1\n")
    out = root / "run"
    assert main(["run", "--config", str(root / "small.toml"), "--out", str(out), "--quiet",
                 "--no-report", "--workers", "1"]) == 0
    return out


def heavy_modules_after(imports: str, heavy: tuple[str, ...] = ("torch", "libsumo")) -> list[str]:
    """Which of `heavy` a fresh interpreter has loaded after `import {imports}`."""
    import sys

    code = (f"import sys, {imports}; "
            f"print(','.join(m for m in {heavy!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    return [m for m in out.strip().split(",") if m]
