"""A play study directory: created on first use with its configuration, one participant
added per session, the tables merged from every finished participant.

The layout is `moodcross run`'s (moodcross.runner), so `moodcross report DIR` works on it;
manifest.json says `"kind": "play"` and lists the recorded participants.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from moodcross.config import DriverSettings, StudyConfig, diff_configs, load_config, to_toml
from moodcross.errors import MoodcrossError
from moodcross.records import ParticipantFiles, merge_parts
from moodcross.rundir import lock, read_manifest, write_manifest
from moodcross.runner import versions

PLAY_WARMUP_TRIALS = 10
"""Practice trials when no --config says otherwise: ~3 minutes at ~18 s a trial (the paper)."""


def study_config(study: Path, config_file: str | None) -> StudyConfig:
    """The --config file; else the study's recorded config.toml; else the defaults with
    play's warm-up. The human car is always the `human` driver: a simulated driver's
    parameters from a batch config are dropped."""
    recorded = study / "config.toml"
    if config_file:
        config = load_config(config_file)
    elif recorded.is_file():
        return load_config(recorded)
    else:
        config = replace(StudyConfig(), warmup_trials=PLAY_WARMUP_TRIALS)
    if config.driver.name != "human":
        config = replace(config, driver=DriverSettings(name="human"))
    return config


def recorded_trials(study: Path, participant: int) -> int:
    return ParticipantFiles(study, participant).counts()[0]


def prepare(study: Path, config: StudyConfig, participant: int, resume: bool) -> None:
    """Create the study directory, or check that it is a play study with this config; refuse
    a participant already recorded, or one half-recorded unless resuming."""
    if isinstance(participant, bool) or not 0 <= participant < config.participants:
        raise MoodcrossError(
            f"--participant must be in 0..{config.participants - 1} (got {participant}); the "
            f"study's 'participants' ({config.participants}) bounds the counterbalancing")
    try:
        _prepare(study, config, participant, resume)
    except OSError as exc:
        raise MoodcrossError(f"{study}: cannot use as study directory: "
                             f"{exc.strerror or exc}") from None


def _prepare(study: Path, config: StudyConfig, participant: int, resume: bool) -> None:
    recorded = study / "config.toml"
    if study.exists() and any(study.iterdir()):
        if not recorded.is_file() or read_manifest(study).get("kind") != "play":
            raise MoodcrossError(f"{study}: exists and is not a moodcross play study")
        differences = diff_configs(load_config(recorded), config)
        if differences:
            raise MoodcrossError(f"{study}: this study was set up with another configuration: "
                                 + "; ".join(differences))
    else:
        (study / "parts").mkdir(parents=True, exist_ok=True)
        recorded.write_text(to_toml(config), encoding="utf-8")
        write_manifest(study, kind="play", seed=config.seed, participants=[],
                        versions=versions())
    # one session at a time per study: two would append to the same part files and manifest
    lock(study)
    per_participant = config.blocks * config.trials_per_block
    if ParticipantFiles(study, participant).is_done(per_participant):
        raise MoodcrossError(f"{study}: participant {participant} is already recorded; "
                             "choose another --participant")
    kept = recorded_trials(study, participant)
    if kept and not resume:
        raise MoodcrossError(f"{study}: participant {participant} has an interrupted session "
                             f"({kept} trials recorded); continue it with --resume")
    if resume and not kept:
        raise MoodcrossError(f"{study}: participant {participant} has nothing to resume")


def finished(study: Path, config: StudyConfig) -> list[int]:
    per_participant = config.blocks * config.trials_per_block
    return [p for p in range(config.participants)
            if ParticipantFiles(study, p).is_done(per_participant)]


def merge(study: Path, config: StudyConfig) -> list[int]:
    """trials.csv / decisions.csv from every finished participant, listed in the manifest."""
    done = finished(study, config)
    merge_parts(study, done)
    write_manifest(study, participants=done)
    return done


def note_session(study: Path, participant: int, **fields: object) -> None:
    """Record a participant's session state (status, music) in manifest.json."""
    sessions = dict(read_manifest(study).get("sessions", {}))
    sessions[str(participant)] = {**sessions.get(str(participant), {}), **fields}
    write_manifest(study, sessions=sessions, versions=versions())
