"""Frames of CrossingEnv: one per simulation step, moving cars, a crash, a video, a window."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import sumo_net
from sumo_net.env import CrossingEnv

pytestmark = pytest.mark.usefixtures("no_world_left_open")
MAP = 480  # the map is the frame's left square; the panel is to its right


def on_map(img):
    """The map without its legend (bottom left) and without the panel."""
    img = img[:, :MAP].copy()
    img[MAP - 92:, :200] = 0
    return img


def blue(img):
    img = on_map(img)
    return np.argwhere((img[..., 2] > 200) & (img[..., 0] < 60))


def red(img):
    img = on_map(img)
    return np.argwhere((img[..., 0] > 200) & (img[..., 2] < 60) & (img[..., 1] < 60))


def yellow_pixels(img) -> int:
    return int(((img[..., 0] > 240) & (img[..., 1] > 190) & (img[..., 2] < 20)).sum())


@pytest.mark.parametrize("simulation", ["local", "worker"])
def test_rgb_array_list_has_one_frame_per_simulation_step(simulation) -> None:
    env = CrossingEnv(render_mode="rgb_array_list", simulation=simulation)
    assert env.metadata["render_fps"] == round(1 / env.spec_net.step_length)
    obs, _ = env.reset(seed=0)
    frames = env.render()
    assert len(frames) == 1  # the reset's frame
    done = False
    while not done:
        obs, _, done, _, _ = env.step(0)
        frames += env.render()
    steps = round(float(obs[4]) / env.spec_net.step_length)
    assert len(frames) == steps + 1
    assert all(f.shape == frames[0].shape and f.dtype == np.uint8 for f in frames)
    assert frames[0].shape[2] == 3
    # consecutive frames differ while the cars move; the AV moves east, the human north
    changed = sum(not np.array_equal(a, b) for a, b in zip(frames, frames[1:], strict=False))
    assert changed >= steps - 1
    assert blue(frames[20])[:, 1].mean() > blue(frames[0])[:, 1].mean() + 5
    assert red(frames[20])[:, 0].mean() < red(frames[0])[:, 0].mean() - 5
    assert env.render() == []  # render() hands the frames over once
    env.close()


def test_rgb_array_shows_the_current_state_including_the_last_frame() -> None:
    env = gym.make(sumo_net.ENV_ID, render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    done = False
    while not done:
        _, _, done, _, _ = env.step(0)
    last = env.render()
    assert first.shape == last.shape and not np.array_equal(first, last)
    # the finished cars are drawn as outlines at their routes' ends, not dropped
    assert len(blue(last)) and len(red(last))
    env.close()


def test_a_crash_frame_shows_the_crash() -> None:
    # a participant of the v1 world and driver known to meet a FAST AV
    env = CrossingEnv("crossing-v1", driver="mood-v1", render_mode="rgb_array", driver_seed=1)
    env.reset(seed=25, options={"mood": "happy"})
    before = env.render()
    done = False
    while not done:  # FAST, FAST, FAST: this participant's car meets the AV
        _, _, done, _, info = env.step(0)
    assert info["summary"]["crashed"]
    crash = env.render()
    assert yellow_pixels(crash) > yellow_pixels(before) + 200  # the star and the banner
    env.close()


def test_record_video_writes_a_video(tmp_path) -> None:
    """gymnasium's RecordVideo keeps the last frame of each step's list (one per decision);
    save_video below writes every simulation step's."""
    env = gym.wrappers.RecordVideo(gym.make(sumo_net.ENV_ID, render_mode="rgb_array_list"),
                                   str(tmp_path / "videos"), episode_trigger=lambda k: True,
                                   disable_logger=True)
    env.reset(seed=0)
    done = False
    while not done:
        _, _, done, _, _ = env.step(0)
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000


def test_save_video_writes_every_simulation_step(tmp_path) -> None:
    from gymnasium.utils.save_video import save_video
    from moviepy import VideoFileClip

    env = CrossingEnv(render_mode="rgb_array_list")
    env.reset(seed=0)
    done = False
    while not done:
        obs, _, done, _, _ = env.step(0)
    frames = env.render()
    save_video(frames, str(tmp_path), fps=env.metadata["render_fps"], name_prefix="trial")
    env.close()
    (video,) = tmp_path.glob("*.mp4")
    with VideoFileClip(str(video)) as clip:
        assert clip.duration == pytest.approx(len(frames) / env.metadata["render_fps"], abs=0.2)


def test_human_mode_opens_a_window_headless(monkeypatch) -> None:
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.setenv("SDL_AUDIODRIVER", "dummy")
    import pygame

    env = CrossingEnv(render_mode="human")
    env.metadata = {**env.metadata, "render_fps": 1000}  # do not pace the test
    env.reset(seed=0)
    env.step(0)
    surface = pygame.display.get_surface()
    assert surface is not None and surface.get_size() == (MAP + 256, MAP)
    assert env.render() is None
    env.close()
    assert not pygame.display.get_init()


def test_human_mode_without_pygame_names_the_extra(monkeypatch) -> None:
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "pygame" else real(name, *a))
    with pytest.raises(gym.error.DependencyNotInstalled, match=r"moodcross\[viz\]"):
        CrossingEnv(render_mode="human")
