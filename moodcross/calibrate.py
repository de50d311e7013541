"""`moodcross calibrate TARGETS --out DIR`: a world and a driver that meet declared targets.

Every evaluation simulates the same sample (common random numbers: the same participants,
moods, noise and random AV actions), in real SUMO, with no learned model: random-exploration
trials (the paper's phase 1), trials with an always-FAST AV (standing in for exploitation in
the session length), the human alone (the AV standing at its start) for its free-flow passage,
the AV alone under FAST and under SLOW, and a FAST AV against humans who never yield. From
these come the quantities of `moodcross.targets`. A bounded Nelder-Mead search (scipy) over the
file's free parameters minimises the squared distance to each target's wanted value (scaled by
its band), a steep penalty outside a band, and a small pull towards the starting values (the
least change that meets the targets).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from drivers.base import DriverCommand, DriverError
from moodcross.targets import QUANTITIES, WORLD_PARAMS, Targets, TargetsError
from sumo_net.errors import NetworkError
from sumo_net.spec import NetworkSpec, network_table, spec_from_table
from sumo_net.trial import BRAKE, FAST, SLOW, Trial, TrialSummary

# The paper's protocol around the driving (section III): "about 3 minutes to interact with the
# system before recording", "a 3 second pause ... between trials", "A 3 second pause before the
# beginning of each block"; 16 blocks x 12 trials, the first 8 blocks exploring.
PRACTICE_MIN = 3.0
PAUSE_TRIAL_S = 3.0
PAUSE_BLOCK_S = 3.0
BLOCKS, TRIALS_PER_BLOCK, EXPLORE_BLOCKS = 16, 12, 8
PULL = 0.01  # weight of the pull towards the starting values
OUTSIDE = 100.0  # weight of a band's violation


@dataclass(frozen=True, slots=True)
class Passage:
    """When a car's body overlaps the other's path: [enter, leave] in s (None: never)."""

    enter: float | None
    leave: float | None

    def overlaps(self, other: Passage) -> bool:
        if None in (self.enter, self.leave, other.enter, other.leave):
            return False
        return self.enter <= other.leave and other.enter <= self.leave  # type: ignore[operator]


def session_minutes(explore_s: float, exploit_s: float) -> float:
    """The paper's session: practice, the pauses and 192 trials (means of trial durations)."""
    trials = BLOCKS * TRIALS_PER_BLOCK
    explore = EXPLORE_BLOCKS * TRIALS_PER_BLOCK
    pauses = trials * PAUSE_TRIAL_S + BLOCKS * PAUSE_BLOCK_S
    return PRACTICE_MIN + (pauses + explore * explore_s + (trials - explore) * exploit_s) / 60.0


def measure(spec: NetworkSpec, driver: str, params: Mapping[str, Any], targets: Targets
            ) -> dict[str, float]:
    """The target quantities of one world and driver, on the file's fixed sample."""
    trial = Trial(spec, driver, dict(params))
    try:
        return _measure(trial, targets)
    finally:
        trial.close()


def _measure(trial: Trial, targets: Targets) -> dict[str, float]:
    spec, sample, seed = trial.spec, targets.sample, targets.seed
    zone = (spec.av_zone - spec.av_conflict,  # the AV's front enters the human's lane
            spec.av_zone - spec.av_conflict)  # the human's front enters the AV's (same width)
    clear = (spec.av.length + spec.human.width / 2.0, spec.human.length + spec.av.width / 2.0)
    av_alone = {a: _av_alone(trial, a, zone[0], clear[0], seed) for a in (FAST, SLOW)}
    explore, exploit, contested, speed_diff = [], [], [], []
    for p in range(sample.participants):
        speeds: dict[str, list[float]] = {"happy": [], "sad": []}
        for k in range(sample.explore_trials):
            mood = "happy" if k % 2 == 0 else "sad"
            rng = np.random.default_rng([seed, p, k])
            actions = np.random.default_rng([seed, p, k, 1])
            trial.reset(rng, mood, new_participant=k == 0)
            elapsed, summary = _run(trial, lambda _point, a=actions: int(a.integers(3)))
            explore.append(elapsed)
            speeds[mood].append(summary.human_mean_speed)
            # the same participant, music and noise with the AV standing: the free passage
            trial.reset(np.random.default_rng([seed, p, k]), mood, new_participant=False)
            human = _human_alone(trial, zone[1], clear[1])
            contested.append(float(any(human.overlaps(a) for a in av_alone.values())))
        for k in range(sample.exploit_trials):
            mood = "happy" if k % 2 == 0 else "sad"
            trial.reset(np.random.default_rng([seed, p, 1000 + k]), mood, new_participant=False)
            exploit.append(_run(trial, lambda _point: FAST)[0])
        if speeds["happy"] and speeds["sad"]:
            speed_diff.append(float(np.mean(speeds["sad"]) - np.mean(speeds["happy"])))
    return {
        "session_minutes": session_minutes(float(np.mean(explore)), float(np.mean(exploit))),
        "contest_share": float(np.mean(contested)),
        "sad_minus_happy_speed": float(np.mean(speed_diff)) if speed_diff else 0.0,
        "crash_possible": _crash_possible(trial, seed),
        "explore_trial_s": float(np.mean(explore)),
        "exploit_trial_s": float(np.mean(exploit)),
    }


def _run(trial: Trial, policy: Callable[[str], int]) -> tuple[float, TrialSummary]:
    point = "start"
    while point != "end":
        _, point = trial.step(policy(point))
    return trial.snap.time, trial.summary()


def _passage(trial: Trial, car: str, enter: float, leave: float,
             command: Callable[[], DriverCommand | None],
             after: Callable[[str | None, float | None], None]) -> Passage:
    """Step the started trial to its end, timing `car`'s ("av" or "human") passage through
    the conflict zone; `command` gives the human's command (None: its driver's) and `after`
    sees each step's decision point and the leaving time so far."""
    t_in = t_out = None
    while True:
        point = trial.advance(command())
        snap = trial.snap
        pos, done = (snap.av_pos, snap.av_done) if car == "av" else \
            (snap.human_pos, snap.human_done)
        if t_in is None and pos >= enter:
            t_in = snap.time
        if t_out is None and (pos >= leave or done):
            t_out = snap.time
        if point == "end":
            return Passage(t_in, t_out)
        after(point, t_out)


def _human_alone(trial: Trial, enter: float, leave: float) -> Passage:
    """The human's passage with the AV standing at its start (it BRAKEs until the human is
    through), then the AV goes FAST so that the trial ends."""
    standing = [True]
    trial.decide(BRAKE)

    def after(point: str | None, t_out: float | None) -> None:
        if point is not None or (standing[0] and t_out is not None):
            standing[0] = t_out is None
            trial.decide(BRAKE if standing[0] else FAST)

    return _passage(trial, "human", enter, leave, lambda: None, after)


def _av_alone(trial: Trial, action: int, enter: float, leave: float, seed: int) -> Passage:
    """The AV's passage holding `action` from the start, the human parked until it is done."""
    trial.reset(np.random.default_rng([seed, 10**6]), "happy", new_participant=True)
    park, go = DriverCommand.forward(0.0), DriverCommand.forward(trial.spec.slow_speed)
    trial.decide(action)

    def after(point: str | None, _t_out: float | None) -> None:
        if point is not None:
            trial.decide(action)

    return _passage(trial, "av", enter, leave, lambda: go if trial.snap.av_done else park,
                    after)


def _crash_possible(trial: Trial, seed: int) -> float:
    """1.0 if a FAST AV and a human driving on at a steady speed collide in SUMO."""
    limit = min(min(trial.spec.human_path.speeds), trial.spec.human.max_speed)
    for speed in np.linspace(0.2 * limit, limit, 9):
        trial.reset(np.random.default_rng([seed, 10**6 + 1]), "happy", new_participant=False)
        cmd = DriverCommand.forward(float(speed))
        trial.decide(FAST)
        while True:
            point = trial.advance(cmd)
            if point == "end":
                break
            if point is not None:
                trial.decide(FAST)
        if trial.snap.crashed:
            return 1.0
    return 0.0


# ------------------------------------------------------------------------------ the search


@dataclass(frozen=True, slots=True)
class Candidate:
    """One point of the search: the world's table and the driver's parameters."""

    table: dict[str, Any]
    params: dict[str, Any]


def apply(base_table: Mapping[str, Any], base_params: Mapping[str, Any],
          values: Mapping[str, float]) -> Candidate:
    """The base world and driver with the free parameters set to `values`."""
    table = json.loads(json.dumps(base_table))  # a deep copy of plain TOML data
    params = dict(base_params)
    for key, value in values.items():
        if key.startswith("driver."):
            params[key.removeprefix("driver.")] = float(value)
        elif "." in key:
            car, name = key.split(".", 1)
            table.setdefault(car, {})[name] = float(value)
        else:
            table[key] = float(value)
    return Candidate(table, params)


def start_values(targets: Targets, spec: NetworkSpec, params: Mapping[str, Any]
                 ) -> dict[str, float]:
    """Where the search starts: the base world's and driver's own values, inside the bounds."""
    from drivers.traits import MoodParams

    defaults = MoodParams()
    out = {}
    for key, (lo, hi) in targets.free.items():
        if key.startswith("driver."):
            name = key.removeprefix("driver.")
            value = float(params.get(name, getattr(defaults, name)))
        elif key in ("av.start", "human.start"):
            value = getattr(spec, key.split(".")[0]).depart_arc
        elif key == "av.finish":
            value = spec.av_finish_arc
        elif key == "human.finish":
            value = spec.human_finish_arc
        elif "." in key:
            value = getattr(getattr(spec, key.split(".")[0]), key.split(".")[1])
        else:
            value = getattr(spec, key)
        out[key] = min(hi, max(lo, float(value)))
    return out


def objective(achieved: Mapping[str, float], targets: Targets) -> float:
    cost = 0.0
    for t in targets.targets:
        lo, hi = t.band
        scale = max((hi - lo) / 2.0, 1e-3 * max(1.0, abs(lo), abs(hi)))
        value = achieved[t.name]
        if t.want is not None:
            cost += ((value - t.want) / scale) ** 2
        outside = max(lo - value, value - hi, 0.0)
        cost += OUTSIDE * (outside / scale) ** 2 + (OUTSIDE if outside > 0 else 0.0)
    return cost


@dataclass
class Result:
    values: dict[str, float]
    achieved: dict[str, float]
    cost: float
    evaluations: int
    candidate: Candidate
    spec: NetworkSpec


def search(bounds: Mapping[str, tuple[float, float]], start: Mapping[str, float],
           cost: Callable[[dict[str, float]], tuple[float, Any]], budget: int, seed: int,
           progress: Callable[[int, float], None] | None = None
           ) -> tuple[dict[str, float], float, Any, int]:
    """Minimise `cost(values) -> (cost, extra)` over a box: a third of `budget` on a scrambled
    Sobol design (the objectives here have plateaus: times move in 0.1 s steps, so a local
    search alone stalls), then scipy's bounded Nelder-Mead from the best point. Returns the
    best values, their cost, their `extra` and the evaluations made."""
    from scipy.optimize import minimize
    from scipy.stats import qmc

    keys = list(bounds)
    lows = np.array([bounds[k][0] for k in keys])
    highs = np.array([bounds[k][1] for k in keys])
    u0 = (np.array([start[k] for k in keys]) - lows) / (highs - lows)
    best: dict[str, Any] = {"cost": math.inf, "values": dict(start), "extra": None}
    count = 0

    def evaluate(u: np.ndarray) -> float:
        nonlocal count
        count += 1
        values = {k: float(v) for k, v in
                  zip(keys, lows + np.clip(u, 0.0, 1.0) * (highs - lows), strict=True)}
        c, extra = cost(values)
        if c < best["cost"]:
            best.update(cost=c, values=values, extra=extra)
        if progress is not None:
            progress(count, best["cost"])
        return c

    evaluate(u0)
    room = max(0, min(budget // 3, budget - 1 - 2 * len(keys)))
    design = 2 ** int(math.log2(room)) if room >= 2 else 0  # Sobol's balance: a power of 2
    if design:
        for u in qmc.Sobol(len(keys), scramble=True, seed=seed).random_base2(
                int(math.log2(design))):
            evaluate(u)
    lo = (np.array([best["values"][k] for k in keys]) - lows) / (highs - lows)
    step = 0.1 if design else 0.25
    simplex = [lo] + [np.clip(lo + np.eye(len(keys))[i] * (step if lo[i] < 0.5 else -step),
                              0.0, 1.0) for i in range(len(keys))]
    if budget - count > 0:
        minimize(evaluate, lo, method="Nelder-Mead", bounds=[(0.0, 1.0)] * len(keys),
                 options={"maxfev": (budget - count) // 2, "initial_simplex": simplex,
                          "xatol": 1e-3, "fatol": 1e-4})
    # Last, a compass search: one coordinate at a time, clipped to the box, so that optima on
    # a bound (common here: the shortest approach the spec allows) are reached, which a
    # simplex squeezed against a bound is not.
    at = (np.array([best["values"][k] for k in keys]) - lows) / (highs - lows)
    step = 0.25
    while step >= 1 / 64 and count < budget:
        improved = False
        for i in range(len(keys)):
            for sign in (1.0, -1.0):
                if count >= budget:
                    break
                trial = at.copy()
                trial[i] = min(1.0, max(0.0, trial[i] + sign * step))
                if trial[i] == at[i]:
                    continue
                before = best["cost"]
                evaluate(trial)
                if best["cost"] < before:
                    at, improved = trial, True
                    break
        if not improved:
            step /= 2.0
    return best["values"], best["cost"], best["extra"], count


def calibrate(targets: Targets, *, progress: Callable[[int, float], None] | None = None
              ) -> Result:
    """Search the free parameters; the best point found and what it achieves."""
    spec_path, base_table = network_table(targets.network)
    base_table = dict(base_table)
    base_table["net"] = str((spec_path.parent / str(base_table["net"])).resolve())
    if base_table.get("routes"):
        base_table["routes"] = str((spec_path.parent / str(base_table["routes"])).resolve())
    base_table.pop("calibration", None)
    # the trial-limit rule is the simulation's, not the world's: moodcross 0.1's (kept by
    # crossing-v1 so its runs reproduce) does not pass to a world calibrated today
    base_table.pop("limit_brake_waits", None)
    base_spec = spec_from_table(spec_path, base_table)
    base_params: dict[str, Any] = dict(targets.fixed)
    start = start_values(targets, base_spec, base_params)
    lows = np.array([targets.free[k][0] for k in targets.free])
    highs = np.array([targets.free[k][1] for k in targets.free])
    u0 = (np.array([start[k] for k in targets.free]) - lows) / (highs - lows)

    seen: dict[tuple[float, ...], tuple[float, Any]] = {}

    def cost(values: dict[str, float]) -> tuple[float, Any]:
        key = tuple(values[k] for k in targets.free)
        if key not in seen:  # the start is checked first, then searched from: simulate once
            seen[key] = _cost(values)
        return seen[key]

    def _cost(values: dict[str, float]) -> tuple[float, Any]:
        cand = apply(base_table, base_params, values)
        try:
            spec = spec_from_table(spec_path, cand.table)
            achieved = measure(spec, targets.driver, cand.params, targets)
        except (NetworkError, DriverError):
            return 1e6, None  # an impossible world (e.g. no room to stop before the crossing)
        u = (np.array([values[k] for k in targets.free]) - lows) / (highs - lows)
        return objective(achieved, targets) + PULL * float(np.sum((u - u0) ** 2)), \
            (achieved, cand, spec)

    if cost(start)[0] >= 1e6:
        raise TargetsError(f"{targets.path.name}: the starting world is not a valid crossing")
    values, best, extra, count = search(targets.free, start, cost, targets.evaluations,
                                        targets.seed, progress)
    if extra is None:
        raise TargetsError(f"{targets.path.name}: no point of the search gave a valid crossing")
    achieved, cand, spec = extra
    return Result(values, achieved, best, count, cand, spec)


# ------------------------------------------------------------------------------ outputs


def in_band(value: float, band: tuple[float, float]) -> bool:
    return band[0] - 1e-9 <= value <= band[1] + 1e-9


def report_lines(targets: Targets, achieved: Mapping[str, float]) -> list[str]:
    rows = [f"{'target':<24}{'wanted':>9}  {'band':<17}{'achieved':>10}  ok"]
    for t in targets.targets:
        want = "-" if t.want is None else f"{t.want:g}"
        band = f"[{t.band[0]:g}, {t.band[1]:g}]"
        value = achieved[t.name]
        rows.append(f"{t.name:<24}{want:>9}  {band:<17}{value:>10.3f}  "
                    f"{'yes' if in_band(value, t.band) else 'NO'}")
    return rows


def write_outputs(out: Path, targets: Targets, result: Result) -> None:
    """network.toml, driver.toml, study.toml (a config `moodcross run --config` takes) and
    calibration.json."""
    out.mkdir(parents=True, exist_ok=True)
    digest = hashlib.sha256(targets.path.read_bytes()).hexdigest()
    where = (f'targets = "{targets.path}"\ntargets_sha256 = "{digest}"\n'
             f"seed = {targets.seed}\n")
    table = dict(result.candidate.table)
    lines = ["# Written by `moodcross calibrate`: a network spec whose free parameters were "
             "searched", f"# to meet the targets of {targets.path.name} (see calibration.json)."]
    lines += _toml_table(table)
    lines += ["", "[calibration]", 'source = "calibration"', *where.strip().splitlines()]
    (out / "network.toml").write_text("\n".join(lines) + "\n", encoding="utf-8")
    params = {k: v for k, v in sorted(result.candidate.params.items())}
    driver = ["# Written by `moodcross calibrate`: the driver's parameters (the music's effect "
              "is not among them).", "[driver]", f'name = "{targets.driver}"',
              'source = "calibration"', *where.strip().splitlines(), "", "[driver.params]",
              *(f"{k} = {_toml(v)}" for k, v in params.items())]
    (out / "driver.toml").write_text("\n".join(driver) + "\n", encoding="utf-8")
    study = ["# `moodcross run --config study.toml`: the default study on the calibrated world",
             "[network]", 'spec = "network.toml"', "", "[driver]",
             f'name = "{targets.driver}"', 'params_file = "driver.toml"']
    (out / "study.toml").write_text("\n".join(study) + "\n", encoding="utf-8")
    record = {
        "targets_file": str(targets.path), "targets_sha256": digest, "seed": targets.seed,
        "sample": {"participants": targets.sample.participants,
                   "explore_trials": targets.sample.explore_trials,
                   "exploit_trials": targets.sample.exploit_trials},
        "evaluations": result.evaluations, "cost": result.cost,
        "free": {k: {"bounds": list(targets.free[k]), "value": result.values[k],
                     "unit": WORLD_PARAMS.get(k, "driver parameter")} for k in targets.free},
        "targets": [{"name": t.name, "want": t.want, "band": list(t.band),
                     "achieved": result.achieved[t.name], "ok": in_band(result.achieved[t.name],
                                                                       t.band),
                     "measures": QUANTITIES[t.name][0], "source": t.source}
                    for t in targets.targets],
        "also_measured": {k: v for k, v in result.achieved.items()
                          if k not in {t.name for t in targets.targets}},
    }
    (out / "calibration.json").write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")


def _toml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(round(value, 4))
    if isinstance(value, int):
        return str(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return json.dumps(str(value))


def _toml_table(table: Mapping[str, Any]) -> list[str]:
    top = [f"{k} = {_toml(v)}" for k, v in table.items() if not isinstance(v, Mapping)]
    subs = []
    for k, v in table.items():
        if isinstance(v, Mapping):
            subs += ["", f"[{k}]", *(f"{kk} = {_toml(vv)}" for kk, vv in v.items())]
    return top + subs

