"""Where the AV decides and how long a trial may last, derived from a network's geometry.

The paper's third decision point is "upon reaching the intersection", and a BRAKE there must be
able to stop the AV before it enters the other car's path (in the paper's game a car could
wait at the intersection). So the point is placed where a BRAKE from FAST, the fastest the AV
can be going, still stops its front `BRAKE_MARGIN` before the conflict zone; the stop line when
that is earlier. The trial time limit is long enough that both cars finish at the slowest
speeds the study uses, with as many BRAKE waits on the way as random exploration needs.

All positions are arc lengths along the AV's route (m), as in `sumo_net.spec`.
"""

from __future__ import annotations

import math

BRAKE_WAIT = (3.0, 5.0)  # s, the paper's "randomized duration of 3-5 seconds" after a BRAKE
# when that wait starts: once the AV stands ("If the agent stopped, it would make an additional
# decision after waiting"), or at the BRAKE decision itself
BRAKE_WAIT_FROM = ("stop", "command")
BRAKE_MARGIN = 1.0  # m between the AV's front after a BRAKE and the conflict zone
# A human cruise speed below this share of the lane's limit is slower than any participant
# the `mood` driver draws within 3 sd under sad music (0.34 of the limit, docs/drivers.md),
# so a trial limit that lets a car finish at it lets every plausible driver finish.
SLOWEST_LIMIT_SHARE = 0.3
# The paper's trials had no time limit, so the simulation's must not cut its protocol short:
# a randomly exploring AV BRAKEs at a third of its decisions and decides again after each
# wait, so at three decision points it BRAKEs more than 9 times in fewer than 1 trial in 1000
# (`exploration_brake_tail`). moodcross 0.1 allowed 2 (spec key `limit_brake_waits`), which
# on a short crossing timed out ~2% of exploration trials.
BRAKE_WAITS_IN_LIMIT = 9


def zone_entry(conflict: float, other_lane_width: float, crossing_angle: float) -> float:
    """Arc at which a front bumper enters the other route's lane: the conflict point less
    half the other lane's width, measured along this route (longer when the roads cross at a
    slant; a merge, angle ~0, is entered at the merge point itself)."""
    sine = abs(math.sin(crossing_angle))
    if sine < 0.2:  # merging, or nearly: the lanes overlap only from the merge point on
        return conflict
    return conflict - other_lane_width / 2.0 / sine


def stopping_distance(speed: float, decel: float, step: float) -> float:
    """Distance SUMO's Euler update covers while braking from `speed` at `decel`, from the
    step the command takes effect: the speed drops by decel * step, then the car moves
    speed * step, each step."""
    if speed <= 0.0:
        return 0.0
    drop = decel * step
    n = math.floor(speed / drop)
    # sum_{k=1..n} (speed - k * drop) * step
    return step * (n * speed - drop * n * (n + 1) / 2.0)


def brake_reach(speed: float, decel: float, step: float) -> float:
    """Furthest the AV's front gets past a decision point when it BRAKEs there: up to one
    step's travel before the event is seen (the AV passes the point within a step), then the
    stop, which starts in the very next step (measured on SUMO 1.28: tests/test_timing.py)."""
    return speed * step + stopping_distance(speed, decel, step)


def intersection_point(zone: float, stopline: float, fast: float, decel: float,
                       step: float) -> float:
    """The third decision point: the stop line, or earlier where a BRAKE from FAST still
    stops `BRAKE_MARGIN` before the conflict zone."""
    return min(stopline, zone - BRAKE_MARGIN - brake_reach(fast, decel, step))


def exploration_brake_tail(waits: int, *, points: int = 3, p_brake: float = 1.0 / 3.0) -> float:
    """P(more than `waits` BRAKEs in one trial) for an AV choosing uniformly at random at each
    of `points` decision points and again after every BRAKE (a negative binomial count)."""
    go = 1.0 - p_brake
    within = sum(math.comb(k + points - 1, k) * p_brake**k * go**points
                 for k in range(waits + 1))
    return max(0.0, 1.0 - within)


def derived_max_trial_time(*, av_length: float, human_length: float, slow: float, fast: float,
                           av_accel: float, av_decel: float, human_limit: float,
                           human_accel: float, brake_waits: int = BRAKE_WAITS_IN_LIMIT) -> float:
    """A trial limit (s, whole seconds) within which both cars finish: the AV at SLOW, the
    human at `SLOWEST_LIMIT_SHARE` of its route's lowest speed limit, each from a standstill,
    plus `brake_waits` BRAKE waits (the longest wait, and stopping from and regaining FAST)."""
    human_slow = SLOWEST_LIMIT_SHARE * human_limit
    av_drive = av_length / slow + slow / (2.0 * av_accel)
    human_drive = human_length / human_slow + human_slow / (2.0 * human_accel)
    wait = BRAKE_WAIT[1] + fast / av_decel + fast / av_accel
    return float(math.ceil(max(av_drive, human_drive) + brake_waits * wait))
