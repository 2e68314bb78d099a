"""The paper's 200 x 300 RGB frame of a Lunar Lander scene, drawn directly with OpenCV.

Gymnasium's ``LunarLander.render`` draws a 600 x 400 pygame surface; the paper's frames are
200 x 300. Drawing straight at the small size is many times faster than pygame + resize (see
``python -m pipeline bench env``), which matters because RL training needs one frame per step. The
scene is the same as Gymnasium's (a test compares the two): black sky, white ground, the lander
and its legs in Gymnasium's colours, engine particles coloured by their remaining life, the pad's
flags, and the 3x3 region grid of the paper's Figure 1 on top.

The terrain, which does not move within an episode, is drawn once per episode and copied.
"""

from __future__ import annotations

import cv2
import numpy as np
from gymnasium.envs.box2d.lunar_lander import LunarLander

from pipeline.regions import COLUMNS, ROWS, WORLD_H, WORLD_W

FRAME_H, FRAME_W = 200, 300
FRAME_SHAPE = (FRAME_H, FRAME_W, 3)
PIXELS_PER_UNIT = FRAME_W / WORLD_W  # 15 px per world unit: Gymnasium's 30, halved
SKY = (0, 0, 0)
GROUND = (255, 255, 255)
FLAG_POLE = (255, 255, 255)
FLAG = (204, 204, 0)
GRID = (128, 128, 128)
SUBPIXEL_BITS = 3  # OpenCV's fixed-point "shift": vertices to 1/8 pixel
_SUBPIXEL = float(1 << SUBPIXEL_BITS)
# Gymnasium draws particles with a 2 px radius at 600 x 400; after its 2x downsampling they look
# like dots about a pixel wide, which a radius of half a pixel (in 1/8 px units) matches.
PARTICLE_RADIUS = 4
FLAG_POLE_PX = 50 / 2  # Gymnasium's flag geometry, in its 600 x 400 pixels, halved
FLAG_W_PX, FLAG_H_PX = 25 / 2, 10 / 2


def _to_pixels(points: np.ndarray) -> np.ndarray:
    """World (x, y) points -> OpenCV fixed-point pixel coordinates (y down)."""
    pixels = np.empty_like(points)
    pixels[:, 0] = points[:, 0] * PIXELS_PER_UNIT
    pixels[:, 1] = (WORLD_H - points[:, 1]) * PIXELS_PER_UNIT
    return np.rint(pixels * _SUBPIXEL).astype(np.int32)


def particle_color(ttl: float) -> tuple[int, int, int]:
    """Gymnasium's colour of an engine particle with ``ttl`` life left (red fading to grey)."""
    return (int(max(0.2, 0.15 + ttl) * 255), int(max(0.2, 0.5 * ttl) * 255), int(max(0.2, 0.5 * ttl) * 255))


class FrameRenderer:
    """Draws :data:`FRAME_SHAPE` frames of a (subclass of) Gymnasium ``LunarLander``.

    :param grid: draw the 3x3 region grid (the paper's frames have it).
    """

    def __init__(self, grid: bool = True) -> None:
        self.grid = grid
        self._background: np.ndarray | None = None
        self._terrain_key: tuple | None = None
        self._polygons: dict[int, tuple] = {}  # id(body) -> (body, local polygons)

    def background(self, env: LunarLander) -> np.ndarray:
        """Sky and ground of the current episode (cached while the terrain stays)."""
        # Keyed by the terrain's heights: a new episode's list of polygons may reuse the old id().
        key = tuple(poly[0][1] for poly in env.sky_polys)
        if key != self._terrain_key:
            frame = np.empty(FRAME_SHAPE, dtype=np.uint8)
            frame[:] = SKY
            ground = [poly[0] for poly in env.sky_polys] + [env.sky_polys[-1][1]]
            ground += [(ground[-1][0], 0.0), (ground[0][0], 0.0)]
            cv2.fillPoly(frame, [_to_pixels(np.array(ground))], GROUND, cv2.LINE_AA, SUBPIXEL_BITS)
            self._background = frame
            self._terrain_key = key
            self._polygons.clear()  # a new episode has new bodies
        return self._background

    def _local_polygons(self, body) -> list[np.ndarray]:
        """A body's fixture polygons in its own frame (constant: read from Box2D once per body)."""
        key = id(body)
        cached = self._polygons.get(key)
        if cached is None or cached[0] is not body:
            cached = (body, [np.array(f.shape.vertices, dtype=np.float64) for f in body.fixtures])
            self._polygons[key] = cached
        return cached[1]

    @staticmethod
    def _draw_flags(frame: np.ndarray, env: LunarLander) -> None:
        for x in (env.helipad_x1, env.helipad_x2):
            fx = x * PIXELS_PER_UNIT
            fy = (WORLD_H - env.helipad_y) * PIXELS_PER_UNIT
            top = fy - FLAG_POLE_PX
            cv2.line(frame, (int(fx), int(fy)), (int(fx), int(top)), FLAG_POLE, 1)
            flag = np.array([[fx, top], [fx, top + FLAG_H_PX], [fx + FLAG_W_PX, top + FLAG_H_PX / 2]])
            cv2.fillPoly(frame, [np.rint(flag * _SUBPIXEL).astype(np.int32)], FLAG, cv2.LINE_AA, SUBPIXEL_BITS)

    def __call__(self, env: LunarLander) -> np.ndarray:
        """A new ``uint8`` array of shape :data:`FRAME_SHAPE` showing the env's current state."""
        frame = self.background(env).copy()
        if env.particles:  # one conversion for all particles: each Box2D attribute read is slow
            centres = _to_pixels(np.array([p.position for p in env.particles]))
            for (x, y), particle in zip(centres.tolist(), env.particles, strict=True):
                colour = particle_color(particle.ttl)
                cv2.circle(frame, (x, y), PARTICLE_RADIUS, colour, -1, cv2.LINE_AA, SUBPIXEL_BITS)
        for body in env.drawlist:
            local = self._local_polygons(body)
            (x, y), angle = body.position, body.angle
            cos, sin = np.cos(angle), np.sin(angle)
            rotation = np.array([[cos, sin], [-sin, cos]])
            for polygon in local:
                pixels = _to_pixels(polygon @ rotation + (x, y))
                cv2.fillPoly(frame, [pixels], body.color1, cv2.LINE_AA, SUBPIXEL_BITS)
                cv2.polylines(frame, [pixels], True, body.color2, 1, cv2.LINE_AA, SUBPIXEL_BITS)
        self._draw_flags(frame, env)  # Gymnasium draws them over everything but the grid
        if self.grid:
            for column in range(1, len(COLUMNS)):
                x = round(column * FRAME_W / len(COLUMNS))
                frame[:, x] = GRID
            for row in range(1, len(ROWS)):
                y = round(row * FRAME_H / len(ROWS))
                frame[y, :] = GRID
        return frame
