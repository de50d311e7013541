"""Routes picked from a junction (`--junction`, sumo_net.junction) on nets made the ways
docs/networks.md describes: netgenerate, and netconvert from the OpenStreetMap extract in
tests/data/town.osm; check-net's junction listing; a wrong path reported as missing first."""

from __future__ import annotations

import csv
import subprocess
import tomllib
from pathlib import Path

import gymnasium as gym
import pytest
import sumolib

import sumo_net  # noqa: F401  (registers the env)
from moodcross.cli import main
from sumo_net.errors import NetworkError
from sumo_net.junction import movements
from sumo_net.netbuild import netconvert_binary
from sumo_net.spec import junctions, load_network

OSM = Path(__file__).parent / "data" / "town.osm"
SMALL = "participants = 1\nblocks = 2\ntrials_per_block = 2\nexplore_blocks = 1\n"


def _tool(name: str) -> str:
    return str(Path(netconvert_binary()).with_name(name))


@pytest.fixture(scope="module")
def grid(tmp_path_factory) -> Path:
    """A 3x3 grid of 120 m streets: 4 corners (two arms), 4 T junctions, one 4-arm one."""
    out = tmp_path_factory.mktemp("grid") / "grid.net.xml"
    subprocess.run([_tool("netgenerate"), "--grid", "--grid.number", "3", "--grid.length",
                    "120", "--no-turnarounds", "true", "-o", str(out)], check=True,
                   capture_output=True)
    return out


@pytest.fixture(scope="module")
def town(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("town") / "town.net.xml"
    subprocess.run([netconvert_binary(), "--osm-files", str(OSM), "--output.street-names",
                    "true", "-o", str(out)], check=True, capture_output=True)
    return out


def _arms(net: sumolib.net.Net, node_id: str) -> int:
    node = net.getNode(node_id)
    return len({e.getFromNode().getID() for e in node.getIncoming()
                if e.getFunction() != "internal"})


def test_check_net_lists_exactly_the_junctions_with_a_crossing_pair(grid, capsys):
    net = sumolib.net.readNet(str(grid), withInternal=True)
    found = junctions(grid)
    listed = [j for j, _ in found]
    # every junction with three or more arms has two crossing movements; corners have none
    expected = sorted(n.getID() for n in net.getNodes()
                      if n.getType() != "internal" and _arms(net, n.getID()) >= 3)
    assert listed == expected and len(listed) == 5
    assert main(["check-net", str(grid)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith(f"{grid}: 5 junction(s)")
    for line, (junction, spec) in zip(out[1:], found, strict=True):
        assert line.split()[0] == junction
        assert f"AV {','.join(spec.av.route)}" in line
        assert f"human {','.join(spec.human.route)}" in line


def test_picked_routes_cross_at_the_junction_and_prefer_straight_movements(grid):
    net = sumolib.net.readNet(str(grid), withInternal=True)
    for junction, spec in junctions(grid):
        assert spec.junction == junction
        again = load_network(grid, junction=junction)
        assert again.av.route == spec.av.route and again.human.route == spec.human.route
    center = load_network(grid, junction="B1")
    directions = {(m.approach.getID(), m.exit.getID()): m.direction
                  for m in movements(net.getNode("B1"))}
    for route in (center.av.route, center.human.route):
        i = next(k for k, e in enumerate(route) if net.getEdge(e).getToNode().getID() == "B1")
        assert directions[route[i], route[i + 1]] == "s"
    # the human comes from the AV's right, as on the shipped crossing
    av_in = net.getEdge(center.av.route[0]).getShape()
    hu_in = net.getEdge(center.human.route[0]).getShape()
    ax, ay = av_in[-1][0] - av_in[-2][0], av_in[-1][1] - av_in[-2][1]
    hx, hy = hu_in[-1][0] - hu_in[-2][0], hu_in[-1][1] - hu_in[-2][1]
    assert ax * hy - ay * hx > 0


def test_junction_errors_are_one_line_and_a_missing_file_comes_first(grid, tmp_path, capsys):
    missing = tmp_path / "nope.net.xml"
    for argv in (["check-net", str(missing)], ["check-net", str(missing), "--junction", "B1"],
                 ["run", "--net", str(missing), "--out", str(tmp_path / "r")],
                 ["run", "--net", str(missing), "--junction", "B1", "--out",
                  str(tmp_path / "r")]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "file not found" in err and err.count("\n") == 1, (argv, err)
    assert not (tmp_path / "r").exists()
    cases = {("--junction", "ZZ"): "junction 'ZZ' does not exist",
             ("--junction", "A0"): "junction 'A0'",  # a corner: nothing crosses
             ("--junction", "B1", "--av-route", "A1B1,B1C1"): "not both"}
    for extra, message in cases.items():
        assert main(["check-net", str(grid), *extra]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err
    with pytest.raises(NetworkError, match="needs --av-route and --human-route, or --junction"):
        load_network(grid)


def test_osm_extract_gives_both_junctions_and_their_streets(town):
    net = sumolib.net.readNet(str(town), withInternal=True)
    found = dict(junctions(town))
    assert sorted(found) == ["10", "13"]  # the crossing and the T junction; the rest end
    cross = found["10"]
    streets = {net.getEdge(e).getName() for e in (*cross.av.route, *cross.human.route)}
    assert streets == {"Main Street", "Oak Street"}
    assert cross.junction == "10" and cross.junction_type == "priority"


def test_a_study_on_the_osm_crossing_picked_with_junction(town, tmp_path, capsys):
    config = tmp_path / "small.toml"
    config.write_text(SMALL)
    out = tmp_path / "run"
    assert main(["run", "--config", str(config), "--net", str(town), "--junction", "10",
                 "--workers", "1", "--out", str(out), "--quiet", "--no-report"]) == 0
    recorded = tomllib.loads((out / "config.toml").read_text())["network"]
    assert recorded["junction"] == "10" and recorded["av_route"] == []
    with open(out / "trials.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4 and all(r["participant"] == "0" for r in rows)
    assert out.joinpath("decisions.csv").read_text().count("\n") > 4


def test_env_takes_the_clis_network_routes_and_junction(town, grid):
    spec = load_network(town, junction="10")
    env = gym.make("moodcross/Crossing-v0", network=str(town), junction="10")
    try:
        assert env.unwrapped.spec_net.av.route == spec.av.route
        obs, _ = env.reset(seed=0)
        assert obs[0] == pytest.approx(spec.av.length - spec.av_conflict, abs=1e-4)
    finally:
        env.close()
    b1 = load_network(grid, junction="B1")
    env = gym.make("moodcross/Crossing-v0", network=str(grid), av_route=list(b1.av.route),
                   human_route=list(b1.human.route), simulation="worker")
    try:
        assert env.unwrapped.spec_net.human.route == b1.human.route
        env.reset(seed=1)
        env.step(0)
    finally:
        env.close()


def test_play_takes_junction_and_refuses_a_wrong_one_before_any_window(town, tmp_path,
                                                                          capsys):
    assert main(["play", "--study", str(tmp_path / "s"), "--participant", "0", "--net",
                 str(town), "--junction", "99"]) == 2
    err = capsys.readouterr().err
    assert "junction '99' does not exist" in err and err.count("\n") == 1
