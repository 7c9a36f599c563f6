"""Rendering: rgb frames, lazy pygame, GIF writing, a clear error without the extra."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from gymnasium.error import DependencyNotInstalled

import formation_envs as fe
from formation_envs import render


def test_rgb_frames_change_as_the_robots_move():
    env = fe.parallel_env("triangle_obstacle", render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    assert first.dtype == np.uint8 and first.ndim == 3 and first.shape[2] == 3
    for _ in range(20):
        env.step({a: np.array([1.0, 0.2]) for a in env.agents})
    second = env.render()
    assert second.shape == first.shape and np.any(second != first)
    # robots are drawn in their colours, obstacles dark
    colours = {tuple(c) for c in second.reshape(-1, 3)[::7]}
    assert render.PALETTE[0] in colours
    env.close()


def test_constructing_an_env_does_not_import_pygame():
    code = ("import sys, formation_envs as fe; e = fe.parallel_env('triangle', render_mode='rgb_array'); "
            "e.reset(seed=0); print('pygame' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_missing_pygame_names_the_extra(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def fake_import(name, *args, **kwargs):
        if name == "pygame":
            raise ImportError("No module named 'pygame'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake_import)
    env = fe.parallel_env("triangle", render_mode="rgb_array")
    env.reset(seed=0)
    with pytest.raises(DependencyNotInstalled, match=r"formation-envs\[render\]"):
        env.render()


def test_episode_gif(tmp_path):
    env = fe.parallel_env("triangle", render_mode="rgb_array", max_cycles=8)
    env.reset(seed=0)
    frames = [env.render()]
    while env.agents:
        env.step({a: np.array([0.5, 0.1]) for a in env.agents})
        frames.append(env.render())
    path = render.save_video(frames, tmp_path / "episode.gif", fps=10)
    import imageio.v2 as imageio

    back = imageio.mimread(path)
    assert len(back) == 9 and back[0].shape[:2] == frames[0].shape[:2]
    with pytest.raises(ValueError, match=".gif or .mp4"):
        render.save_video(frames, tmp_path / "x.avi")
    pytest.importorskip("imageio_ffmpeg")
    mp4 = render.save_video(frames, tmp_path / "episode.mp4", fps=10)
    reader = imageio.get_reader(mp4)
    assert reader.count_frames() == 9
    assert reader.get_meta_data()["size"] == (frames[0].shape[1], frames[0].shape[0])


def test_human_mode_returns_none():
    env = fe.parallel_env("triangle", render_mode="human")
    env.reset(seed=0)
    assert env.render() is None
    env.close()
