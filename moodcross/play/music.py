"""The block songs: files from `--music DIR` (`happy/` and `sad/` subfolders), or generated
placeholder pieces (major key and faster for happy, minor key and slower for sad) that are
marked as placeholders, never validated mood stimuli.

The protocol names each block's song as `<mood>-<k>` (moodcross.protocol, counterbalanced
exactly as `moodcross run`); song k of a pool is the pool's k-th audio file in name order.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from moodcross.errors import MoodcrossError
from moodcross.play import require_pygame

AUDIO_SUFFIXES = (".ogg", ".mp3", ".wav", ".flac")
MOODS = ("happy", "sad")
PLACEHOLDER_NOTE = "generated placeholder pieces, not validated mood stimuli"
RATE = 44100


@dataclass(frozen=True)
class MusicLibrary:
    """Where each song comes from: a folder's files, or placeholders (`folder` None)."""

    folder: Path | None
    pools: dict[str, tuple[Path, ...]]

    @property
    def placeholder(self) -> bool:
        return self.folder is None

    def describe(self, song: str) -> str:
        """The song's file (relative to the music folder) or its placeholder name."""
        if self.folder is None:
            return f"placeholder:{song}"
        return str(self.file(song).relative_to(self.folder))

    def file(self, song: str) -> Path:
        mood, _, number = song.rpartition("-")
        return self.pools[mood][int(number) - 1]


def load_music(folder: Path | None, songs_per_mood: int) -> MusicLibrary:
    """Check a --music folder (one line naming what is wrong) or choose the placeholders."""
    if folder is None:
        return MusicLibrary(None, {})
    folder = Path(folder)
    if not folder.is_dir():
        raise MoodcrossError(f"--music {folder}: not a folder")
    for mood in MOODS:
        if not (folder / mood).is_dir():
            raise MoodcrossError(f"--music {folder}: no {mood}/ subfolder; expected happy/ and "
                                 f"sad/ with audio files ({', '.join(AUDIO_SUFFIXES)})")
    pools: dict[str, tuple[Path, ...]] = {}
    for mood in MOODS:
        sub = folder / mood
        files = tuple(sorted(p for p in sub.iterdir()
                             if p.is_file() and p.suffix.lower() in AUDIO_SUFFIXES))
        if len(files) < songs_per_mood:
            raise MoodcrossError(
                f"--music {folder}: {mood}/ has {len(files)} audio file(s) but the study "
                f"plays {songs_per_mood} songs per mood (config 'songs_per_mood'); add songs "
                f"or set songs_per_mood = {max(len(files), 1)}")
        pools[mood] = files[:songs_per_mood]
    return MusicLibrary(folder, pools)


_MAJOR, _MINOR = (0, 2, 4, 5, 7, 9, 11), (0, 2, 3, 5, 7, 8, 10)


def synthesise(song: str, seconds: float = 24.0, rate: int = RATE) -> np.ndarray:
    """A placeholder piece for `<mood>-<k>` as int16 stereo samples: happy in a major key at
    132 bpm, sad in a minor key at 66 bpm, a low chord under a melody; song k moves the key
    and the melody (drawn from a generator seeded by the song's name, so it never varies)."""
    mood, _, number = song.rpartition("-")
    k = int(number) if number.isdigit() else 0
    happy = mood == "happy"
    scale, bpm = (_MAJOR, 132.0) if happy else (_MINOR, 66.0)
    tonic = (60 if happy else 57) + (k * 5) % 12 - 6  # MIDI note; k walks round the keys
    rng = np.random.default_rng([k, 1 if happy else 2])
    beat = 60.0 / bpm
    out = np.zeros(int(seconds * rate))
    degree, start = 0, 0.0
    while start < seconds:  # melody: a bounded random walk over the scale
        degree = int(np.clip(degree + rng.integers(-2, 3), -3, 9))
        octave, step = divmod(degree, 7)
        note = tonic + 12 * (octave + 1) + scale[step]
        length = beat * (0.5 if happy and rng.random() < 0.5 else 1.0)
        _add_tone(out, rate, start, length, note, 0.25)
        start += length
    for bar in range(int(seconds / (4 * beat)) + 1):  # chords: tonic / subdominant pattern
        root = (0, 3, 4, 0)[bar % 4] if happy else (0, 5, 3, 4)[bar % 4]
        for third in (0, 2, 4):
            octave, step = divmod(root + third, 7)
            _add_tone(out, rate, bar * 4 * beat, 4 * beat, tonic + 12 * octave + scale[step],
                      0.12)
    out *= 0.6 / max(1e-9, float(np.abs(out).max()))
    mono = (out * 32767).astype(np.int16)
    return np.ascontiguousarray(np.stack([mono, mono], axis=1))


def _add_tone(out: np.ndarray, rate: int, start: float, length: float, note: int,
              gain: float) -> None:
    """Add one note (sine, 20 ms attack, exponential decay) to `out` in place."""
    i0, i1 = int(start * rate), min(len(out), int((start + length) * rate))
    if i0 >= i1:
        return
    local = np.arange(i1 - i0) / rate
    freq = 440.0 * 2 ** ((note - 69) / 12)
    envelope = np.minimum(1.0, local / 0.02) * np.exp(-2.5 * local)
    out[i0:i1] += gain * envelope * np.sin(2 * np.pi * freq * (local + start))


class MusicPlayer:
    """Plays one song at a time, looped, through pygame's mixer."""

    def __init__(self, library: MusicLibrary) -> None:
        self.pg = require_pygame()
        self.library = library
        try:
            self.pg.mixer.init(frequency=RATE, channels=2)
        except self.pg.error as exc:
            raise MoodcrossError(f"no audio output ({exc}); to run silently set "
                                 "SDL_AUDIODRIVER=dummy") from None
        self.rate, _, self.channels = self.pg.mixer.get_init()
        self._sound: Any = None
        self.playing: str | None = None

    def play(self, song: str) -> None:
        self.stop()
        pg = self.pg
        if self.library.placeholder:
            samples = synthesise(song, rate=self.rate)
            if self.channels != 2:
                samples = np.ascontiguousarray(np.repeat(samples[:, :1], self.channels, axis=1))
            sound = self._sound = pg.sndarray.make_sound(samples)
            sound.play(loops=-1)
        else:
            path = self.library.file(song)
            try:
                pg.mixer.music.load(str(path))
                pg.mixer.music.play(loops=-1)
            except pg.error as exc:
                raise MoodcrossError(f"cannot play {path}: {exc}") from None
        self.playing = song

    def stop(self) -> None:
        if self._sound is not None:
            self._sound.stop()
            self._sound = None
        elif self.playing is not None:
            self.pg.mixer.music.stop()
        self.playing = None

    def close(self) -> None:
        self.stop()
        self.pg.mixer.quit()
