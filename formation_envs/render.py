"""Rendering: ``rgb_array`` frames and a ``human`` window (pygame-ce), episode videos.

pygame is imported lazily, on the first frame, so constructing an environment
never initialises it; without the ``render`` extra the first frame raises a
:class:`gymnasium.error.DependencyNotInstalled` naming the extra. A frame shows
the leader's path (grey), the obstacles (dark discs, their activation range
dotted), recent trails of the robots, the robots as oriented triangles, their
virtual references as rings with a line to their robot, and the leader as a
black cross, plus the time and the formation error.
"""

from __future__ import annotations

import os
from collections import deque
from collections.abc import Sequence

import numpy as np
from gymnasium.error import DependencyNotInstalled

from .atomic import atomic_path
from .config import ScenarioConfig

#: One distinct colour per robot (cycled).
PALETTE = (
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207),
)


def _import_pygame():
    try:
        import pygame
    except ImportError as exc:
        raise DependencyNotInstalled(
            "rendering needs pygame-ce: pip install 'formation-envs[render]'"
        ) from exc
    return pygame


class Renderer:
    """Draws one env of a simulator.

    Args:
        config: The scenario (fixes the drawing area: path, start poses, obstacles).
        render_mode: ``"rgb_array"`` or ``"human"``.
        size: Frame width in pixels (height follows the scene's aspect ratio).
        trail: Number of past positions drawn behind each robot.
        fps: Frame rate of the human window.
    """

    def __init__(
        self,
        config: ScenarioConfig,
        render_mode: str,
        size: int = 640,
        trail: int = 60,
        fps: int = 20,
    ) -> None:
        if render_mode not in ("rgb_array", "human"):
            raise ValueError(f"render_mode: must be 'rgb_array' or 'human', got {render_mode!r}")
        self.config = config
        self.render_mode = render_mode
        self.fps = fps
        pts = [config.path.sample(400), np.asarray(config.initial_poses)[:, :2]]
        if config.obstacles:
            ob = np.asarray(config.obstacles)
            reach = ob[:, 2:3] + config.obstacle_jitter  # moved about at every reset
            pts.append(ob[:, :2] + reach)
            pts.append(ob[:, :2] - reach)
        if config.procedural is not None:  # a new task at every reset: frame the whole area
            pts.append(np.array([[-1.0, -1.0], [1.0, 1.0]]) * config.procedural.extent)
        allp = np.vstack(pts)
        margin = 0.6 + config.formation.scale
        self.lo = allp.min(axis=0) - margin
        hi = allp.max(axis=0) + margin
        extent = hi - self.lo
        self.width = int(size)
        self.scale = self.width / extent[0]
        self.width -= self.width % 2  # even sizes, as H.264 (MP4) needs
        height = int(np.clip(round(extent[1] * self.scale), 120, 4 * self.width))
        self.height = height + height % 2
        self.trails: list[deque] = [deque(maxlen=trail) for _ in range(config.m)]
        self._pygame = None
        self._surface = None
        self._window = None
        self._clock = None
        self._font = None

    def __getstate__(self) -> dict:
        """Pickle without pygame handles (a window cannot travel); they are recreated lazily."""
        state = self.__dict__.copy()
        for key in ("_pygame", "_surface", "_window", "_clock", "_font"):
            state[key] = None
        return state

    # -- state -----------------------------------------------------------------------------

    def clear(self) -> None:
        """Forget the trails (call at reset)."""
        for t in self.trails:
            t.clear()

    def record(self, xy: np.ndarray) -> None:
        """Append robot positions ``(m, 2)`` to the trails."""
        for t, p in zip(self.trails, xy, strict=True):
            t.append((float(p[0]), float(p[1])))

    # -- drawing ---------------------------------------------------------------------------

    def _px(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=np.float64)
        out = np.empty(xy.shape)
        out[..., 0] = (xy[..., 0] - self.lo[0]) * self.scale
        out[..., 1] = self.height - (xy[..., 1] - self.lo[1]) * self.scale
        return out

    def _ensure(self) -> None:
        if self._pygame is not None:
            return
        pygame = _import_pygame()
        self._pygame = pygame
        pygame.font.init()
        self._font = pygame.font.Font(None, 18)
        self._surface = pygame.Surface((self.width, self.height))
        if self.render_mode == "human":
            pygame.display.init()
            pygame.display.set_caption(f"formation-envs: {self.config.name}")
            self._window = pygame.display.set_mode((self.width, self.height))
            self._clock = pygame.time.Clock()

    def draw(
        self,
        pose: np.ndarray,
        refs: np.ndarray,
        leader: np.ndarray,
        t: float,
        formation_error: float,
        task: ScenarioConfig | None = None,
    ) -> np.ndarray | None:
        """Draw one frame; return it (``rgb_array``) or show it (``human``, returns ``None``).

        Args:
            pose: ``(m, 3)`` robot poses.
            refs: ``(m, 2)`` references, world frame.
            leader: ``(2,)`` leader position.
            t: Time [s] (for the caption).
            formation_error: :math:`F(x - x_0)` (for the caption).
            task: The path and obstacles to draw, when they are not the renderer's
                config's (the ``procedural`` scenario's drawn task).
        """
        self._ensure()
        pygame, surf = self._pygame, self._surface
        surf.fill((255, 255, 255))
        s = self.scale
        task = self.config if task is None else task
        path = self._px(task.path.sample(300))
        pygame.draw.lines(surf, (215, 215, 215), False, path.tolist(), max(2, int(0.08 * s)))
        for x, y, r in task.obstacles:
            c = self._px(np.array([x, y]))
            pygame.draw.circle(surf, (90, 90, 90), c.tolist(), max(1, r * s))
            reach = (r + self.config.obstacle_activation) * s
            pygame.draw.circle(surf, (190, 190, 190), c.tolist(), max(1, reach), 1)
        for i, tr in enumerate(self.trails):
            if len(tr) > 1:
                color = tuple(int(0.45 * c + 0.55 * 255) for c in PALETTE[i % len(PALETTE)])
                pygame.draw.lines(surf, color, False, self._px(np.array(tr)).tolist(), 2)
        size = max(6.0, 0.12 * s)
        for i in range(pose.shape[0]):
            color = PALETTE[i % len(PALETTE)]
            p, ref = self._px(pose[i, :2]), self._px(refs[i])
            pygame.draw.line(surf, color, p.tolist(), ref.tolist(), 1)
            pygame.draw.circle(surf, color, ref.tolist(), max(3, size * 0.35), 2)
            phi = -pose[i, 2]  # screen y points down
            tri = np.array([[1.0, 0.0], [-0.6, 0.55], [-0.6, -0.55]]) * size
            rot = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
            pygame.draw.polygon(surf, color, (tri @ rot.T + p).tolist())
        lp = self._px(leader)
        d = max(5.0, 0.08 * s)
        pygame.draw.line(surf, (0, 0, 0), (lp[0] - d, lp[1]), (lp[0] + d, lp[1]), 2)
        pygame.draw.line(surf, (0, 0, 0), (lp[0], lp[1] - d), (lp[0], lp[1] + d), 2)
        text = self._font.render(f"t = {t:6.2f} s   F(x - x0) = {formation_error:.3g}",
                                 True, (20, 20, 20))
        surf.blit(text, (8, 6))
        if self.render_mode == "human":
            self._window.blit(surf, (0, 0))
            pygame.event.pump()
            pygame.display.flip()
            self._clock.tick(self.fps)
            return None
        return np.ascontiguousarray(
            np.transpose(pygame.surfarray.array3d(surf), (1, 0, 2)), dtype=np.uint8
        )

    def draw_sim(self, sim, b: int = 0) -> np.ndarray | None:
        """Draw env ``b`` of a :class:`~formation_envs.sim.FormationSim`."""
        return self.draw(
            sim.pose[b], sim.refs_world[b], sim.leader_xy[b],
            float(sim.steps[b] * sim.config.dt), float(sim.derived.F_robots[b]),
            sim.tasks[b] if sim.tasks is not None else None,
        )

    def restart(self, sim, b: int = 0) -> None:
        """Clear the trails and start them at env ``b``'s current positions (after reset)."""
        self.clear()
        self.record(sim.pose[b, :, :2])

    def close(self) -> None:
        """Close the window (if any) and release pygame's display."""
        if self._window is not None:
            self._pygame.display.quit()
            self._window = None
        self._pygame = None
        self._surface = None


def save_video(frames: Sequence[np.ndarray], path: str | os.PathLike[str], fps: int = 20) -> str:
    """Write ``uint8 (H, W, 3)`` frames to ``path`` (``.gif``, or ``.mp4`` with imageio-ffmpeg).

    The file is written to a temporary name beside ``path`` and then renamed, so
    an interrupted write never leaves a truncated video behind.
    """
    try:
        import imageio.v2 as imageio
    except ImportError as exc:
        raise DependencyNotInstalled(
            "writing videos needs imageio: pip install 'formation-envs[render]'"
        ) from exc
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".gif", ".mp4"):
        raise ValueError(f"video: expected a .gif or .mp4 path, got {path!r}")
    if not frames:
        raise ValueError("video: no frames to write")
    with atomic_path(path) as tmp:
        if ext == ".gif":
            imageio.mimsave(tmp, list(frames), duration=1000.0 / fps, loop=0)
        else:
            try:
                import imageio_ffmpeg  # noqa: F401
            except ImportError as exc:
                raise DependencyNotInstalled(
                    "writing MP4 needs imageio-ffmpeg: pip install 'formation-envs[render]'"
                ) from exc
            imageio.mimsave(tmp, list(frames), fps=fps, macro_block_size=2)
    return path
