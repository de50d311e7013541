"""moodcross.protocol: blocks, phases, counterbalancing and song rotation of paper section III."""

from __future__ import annotations

import dataclasses
from collections import Counter

import pytest

from moodcross.config import StudyConfig
from moodcross.protocol import (
    MOODS,
    TrialPlan,
    counterbalance,
    participant_schedule,
    schedule_table,
)


def recorded(config: StudyConfig, p: int) -> list[TrialPlan]:
    return [t for t in participant_schedule(config, p) if not t.warmup]


def spread(values: list[object], universe: list[object]) -> int:
    counts = Counter(values)
    return max(counts[v] for v in universe) - min(counts[v] for v in universe)


def test_default_schedule_has_the_papers_shape() -> None:
    c = StudyConfig()
    for p in range(4):
        trials = participant_schedule(c, p)
        assert [t.trial for t in trials] == list(range(1, 193))
        assert [t.block for t in trials] == [b for b in range(1, 17) for _ in range(12)]
        assert [t.trial_in_block for t in trials[:13]] == [*range(1, 13), 1]
        phases = Counter(t.phase for t in trials)
        assert phases == {"explore": 96, "unaware": 48, "aware": 48}
        assert all(t.phase == "explore" for t in trials if t.block <= 8)
        assert {t.model for t in trials if t.block <= 8} == {"random"}
        exploit = [t.phase for t in trials if t.block > 8]
        assert exploit == [exploit[0]] * 48 + [exploit[-1]] * 48 and exploit[0] != exploit[-1]


def test_each_block_has_one_song_and_one_mood_and_moods_alternate() -> None:
    c = StudyConfig()
    for p in range(22):
        trials = recorded(c, p)
        blocks = {b: {(t.song, t.mood) for t in trials if t.block == b} for b in range(1, 17)}
        assert all(len(pair) == 1 for pair in blocks.values())
        moods = [next(iter(blocks[b]))[1] for b in range(1, 17)]
        assert all(a != b for a, b in zip(moods, moods[1:], strict=False))
        assert all(song.startswith(mood + "-") for song, mood in
                   (next(iter(blocks[b])) for b in blocks))


@pytest.mark.parametrize("n", [1, 2, 3, 4, 6, 7, 22])
def test_counterbalancing_is_balanced(n: int) -> None:
    c = StudyConfig(participants=n)
    cells = Counter((counterbalance(c, p).first_mood, counterbalance(c, p).first_model)
                    for p in range(n))
    universe = [(m, o) for m in MOODS for o in ("unaware", "aware")]
    assert spread([cell for cell, k in cells.items() for _ in range(k)], universe) <= 1
    first = Counter(recorded(c, p)[0].mood for p in range(n))
    models = Counter(next(t.phase for t in recorded(c, p) if t.phase != "explore")
                     for p in range(n))
    assert abs(first["happy"] - first["sad"]) <= 1
    assert abs(models["unaware"] - models["aware"]) <= 1
    if n % 2 == 0:
        assert first["happy"] == first["sad"] == models["aware"] == n // 2


def test_first_four_participants_fill_the_four_cells_in_order() -> None:
    c = StudyConfig(participants=4, songs_per_mood=4)
    assert [(counterbalance(c, p).first_mood, counterbalance(c, p).first_model)
            for p in range(4)] == [("happy", "unaware"), ("sad", "aware"),
                                   ("happy", "aware"), ("sad", "unaware")]
    assert [counterbalance(c, p).song_offset for p in range(4)] == [0, 1, 2, 3]


@pytest.mark.parametrize("first_mood", ["balanced", "happy"])
@pytest.mark.parametrize("first_model", ["balanced", "aware"])
@pytest.mark.parametrize("songs", [1, 2, 3, 4, 5, 8])
def test_song_rotation_is_balanced_per_block_and_cell(first_mood: str, first_model: str,
                                                      songs: int) -> None:
    for n in (1, 2, 3, 5, 8, 13, 22, 30):
        c = StudyConfig(participants=n, songs_per_mood=songs, first_mood=first_mood,
                        first_model=first_model)
        rows = schedule_table(c)
        for block in range(c.blocks):
            for mood in MOODS:
                heard = [r["songs"][block] for r in rows if r["songs"][block].startswith(mood)]
                if heard:
                    assert spread(heard, [f"{mood}-{i}" for i in range(1, songs + 1)]) <= 1
        cells = [(r["first_mood"], r["first_model"]) for r in rows]
        for cell in set(cells):
            offsets = [r["song_offset"] for r, c in zip(rows, cells, strict=True) if c == cell]
            assert spread(offsets, list(range(songs))) <= 1


def test_every_song_of_the_pool_is_played() -> None:
    c = StudyConfig(songs_per_mood=4)
    for p in range(22):
        songs = Counter(t.song for t in recorded(c, p) if t.trial_in_block == 1)
        assert songs == {f"{m}-{i}": 2 for m in MOODS for i in range(1, 5)}
    eight = StudyConfig()  # the default: one different song per block, as in the paper
    assert len({t.song for t in recorded(eight, 5)}) == 16
    c22 = [r["songs"][0] for r in schedule_table(StudyConfig(songs_per_mood=4))]
    assert set(c22) == {f"{m}-{i}" for m in MOODS for i in range(1, 5)}  # every song opens


def test_forcing_first_mood_and_first_model() -> None:
    c = StudyConfig(participants=6, first_mood="sad", first_model="aware")
    for p in range(6):
        trials = recorded(c, p)
        assert trials[0].mood == "sad"
        assert next(t.phase for t in trials if t.phase != "explore") == "aware"
    # forcing one factor keeps the other balanced on its own
    c = StudyConfig(participants=2, first_mood="happy")
    assert {counterbalance(c, p).first_model for p in range(2)} == {"unaware", "aware"}
    c = StudyConfig(participants=2, first_model="unaware")
    assert {counterbalance(c, p).first_mood for p in range(2)} == {"happy", "sad"}


def test_non_default_sizes() -> None:
    c = StudyConfig(participants=3, blocks=4, trials_per_block=3, explore_blocks=2,
                    songs_per_mood=2)
    trials = participant_schedule(c, 2)
    assert [t.trial for t in trials] == list(range(1, 13))
    assert [t.phase for t in trials] == ["explore"] * 6 + ["aware"] * 3 + ["unaware"] * 3
    assert [t.song for t in trials[::3]] == ["happy-2", "sad-2", "happy-1", "sad-1"]
    # halves that do not fall on a block edge: 3 exploitation blocks of 2 trials
    odd = StudyConfig(participants=1, blocks=4, trials_per_block=2, explore_blocks=1)
    assert [t.phase for t in participant_schedule(odd, 0)] == (
        ["explore"] * 2 + ["unaware"] * 3 + ["aware"] * 3)
    assert schedule_table(odd)[0]["phases"] == ("explore", "unaware", "unaware/aware", "aware")


def test_warmup_trials_come_first_flagged_and_unnumbered() -> None:
    c = StudyConfig(warmup_trials=3)
    trials = participant_schedule(c, 1)
    warm = trials[:3]
    assert [t.trial for t in warm] == [-2, -1, 0] and all(t.warmup for t in warm)
    assert all(t.block == 0 and t.phase == "explore" and t.model == "random" for t in warm)
    assert [t.mood for t in warm] == ["sad", "happy", "sad"]
    assert [t.song for t in warm] == ["practice-sad", "practice-happy", "practice-sad"]
    assert not any(t.warmup for t in trials[3:])
    # the recorded session is the same with or without warm-up
    assert list(trials[3:]) == list(participant_schedule(StudyConfig(), 1))
    keys = [t.seed_key for t in trials]
    assert len(set(keys)) == len(keys) and all(k >= 0 for key in keys for k in key)
    assert trials[3].seed_key == (1,) and warm[-1].seed_key == (0, 0)


def test_schedule_depends_only_on_config_and_participant() -> None:
    small, large = StudyConfig(participants=8), StudyConfig(participants=22)
    assert participant_schedule(small, 7) == participant_schedule(large, 7)
    assert participant_schedule(large, 7) == participant_schedule(large, 7)
    assert participant_schedule(large, 7) != participant_schedule(large, 3)


def test_trial_plans_are_frozen() -> None:
    plan = participant_schedule(StudyConfig(), 0)[0]
    with pytest.raises(dataclasses.FrozenInstanceError):
        plan.mood = "sad"  # type: ignore[misc]


@pytest.mark.parametrize("participant", [-1, 22, True, 1.0])
def test_participant_out_of_range(participant: object) -> None:
    with pytest.raises(ValueError, match=r"participant must be an integer in 0\.\.21"):
        participant_schedule(StudyConfig(), participant)  # type: ignore[arg-type]
