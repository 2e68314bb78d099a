"""The paper's 200 x 300 RGB frame of a Lunar Lander scene, drawn directly with OpenCV.

Gymnasium's ``LunarLander.render`` draws a 600 x 400 pygame surface; the paper's frames are
200 x 300. Drawing straight at the small size is many times faster than pygame + resize (see
``python -m pipeline bench env``), which matters because RL training needs one frame per step. The
scene is the same as Gymnasium's (a test compares the two): black sky, white ground, the lander
and its legs in Gymnasium's colours, engine particles coloured by their remaining life, the pad's
flags, and the 3x3 region grid of the paper's Figure 1 on top.

The terrain, which does not move within an episode, is drawn once per episode and copied;
:meth:`FrameRenderer.downsampled` redraws only the blocks around what moves.
"""

from __future__ import annotations

import cv2
import numpy as np
from gymnasium.envs.box2d.lunar_lander import LunarLander

from pipeline.grid.regions import COLUMNS, ROWS, WORLD_H, WORLD_W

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
# Pixels an antialiased edge, a one-pixel outline or a particle's disc reaches beyond its vertices or
# centre (at most two): the window that :meth:`FrameRenderer.downsampled` redraws keeps this margin.
DRAW_MARGIN = 3


def _to_pixels(points: np.ndarray) -> np.ndarray:
    """World (x, y) points -> OpenCV fixed-point pixel coordinates (y down)."""
    pixels = np.empty_like(points)
    pixels[:, 0] = points[:, 0] * PIXELS_PER_UNIT
    pixels[:, 1] = (WORLD_H - points[:, 1]) * PIXELS_PER_UNIT
    return np.rint(pixels * _SUBPIXEL).astype(np.int32)


def area_downsample(frame: np.ndarray, factor: int) -> np.ndarray:
    """``frame`` made ``factor`` times smaller by pixel-area averaging (OpenCV's ``INTER_AREA``)."""
    if factor == 1:
        return frame
    height, width = frame.shape[0] // factor, frame.shape[1] // factor
    return cv2.resize(frame, (width, height), interpolation=cv2.INTER_AREA)


def particle_colors(ttl: np.ndarray) -> list[tuple[int, int, int]]:
    """Gymnasium's colours of engine particles with ``ttl`` life left (red fading to grey), for all
    of them at once: Gymnasium's float arithmetic, truncated as its ``int()`` truncates."""
    red = (np.maximum(0.2, 0.15 + ttl) * 255).astype(np.int64).tolist()
    rest = (np.maximum(0.2, 0.5 * ttl) * 255).astype(np.int64).tolist()
    return list(zip(red, rest, rest, strict=True))


class FrameRenderer:
    """Draws :data:`FRAME_SHAPE` frames of a (subclass of) Gymnasium ``LunarLander``.

    :param grid: draw the 3x3 region grid (the paper's frames have it).
    """

    def __init__(self, grid: bool = True) -> None:
        self.grid = grid
        self._background: np.ndarray | None = None
        self._terrain: list | None = None  # the sky polygons the background was drawn from
        self._polygons: dict[int, tuple] = {}  # id(body) -> (body, local polygons)
        self._flags: list[tuple] = []  # the episode's flags: (pole foot, pole top, cloth polygon)
        self._flag_boxes: list[tuple] = []  # the pixels each may touch: (lowest, highest) x, y
        self._small_static: dict[int, np.ndarray] = {}  # factor -> the downsampled frame without what moves

    def background(self, env: LunarLander) -> np.ndarray:
        """Sky and ground of the current episode (cached while the terrain stays)."""
        # Each reset makes a new list of sky polygons; holding the old one keeps its id() from reuse.
        if env.sky_polys is not self._terrain:
            frame = np.empty(FRAME_SHAPE, dtype=np.uint8)
            frame[:] = SKY
            ground = [poly[0] for poly in env.sky_polys] + [env.sky_polys[-1][1]]
            ground += [(ground[-1][0], 0.0), (ground[0][0], 0.0)]
            cv2.fillPoly(frame, [_to_pixels(np.array(ground))], GROUND, cv2.LINE_AA, SUBPIXEL_BITS)
            self._background = frame
            self._terrain = env.sky_polys
            self._polygons.clear()  # a new episode has new bodies
            self._flags = self._flag_shapes(env)
            self._flag_boxes = [self._flag_box(flag) for flag in self._flags]
            self._small_static.clear()
        return self._background

    def _local_polygons(self, body) -> tuple[list[np.ndarray], tuple, tuple]:
        """A body's fixture polygons in its own frame, and its fill and outline colours (constant:
        read from Box2D once per body)."""
        key = id(body)
        cached = self._polygons.get(key)
        if cached is None or cached[0] is not body:
            polygons = [np.array(f.shape.vertices, dtype=np.float64) for f in body.fixtures]
            cached = (body, (polygons, body.color1, body.color2))
            self._polygons[key] = cached
        return cached[1]

    @staticmethod
    def _flag_shapes(env: LunarLander) -> list[tuple[tuple[int, int], tuple[int, int], np.ndarray]]:
        """Each flag's pole (end points, whole pixels) and cloth (fixed-point polygon)."""
        shapes = []
        for x in (env.helipad_x1, env.helipad_x2):
            fx = x * PIXELS_PER_UNIT
            fy = (WORLD_H - env.helipad_y) * PIXELS_PER_UNIT
            top = fy - FLAG_POLE_PX
            cloth = np.array([[fx, top], [fx, top + FLAG_H_PX], [fx + FLAG_W_PX, top + FLAG_H_PX / 2]])
            shapes.append(((int(fx), int(fy)), (int(fx), int(top)), np.rint(cloth * _SUBPIXEL).astype(np.int32)))
        return shapes

    @staticmethod
    def _flag_box(flag: tuple) -> tuple[tuple[int, int], tuple[int, int]]:
        """The pixels a flag of :meth:`_flag_shapes` may touch: its lowest and highest (x, y)."""
        (px, py), (_, ty), cloth = flag
        low = np.minimum(cloth.min(axis=0) >> SUBPIXEL_BITS, (px, ty)) - DRAW_MARGIN
        high = np.maximum(cloth.max(axis=0) >> SUBPIXEL_BITS, (px, py)) + DRAW_MARGIN
        return tuple(low.tolist()), tuple(high.tolist())

    def _moving(self, env: LunarLander) -> tuple[np.ndarray | None, list[tuple], list[tuple[int, int, int]]]:
        """What moves, in fixed-point pixels: every point (the vertices of the lander's and its legs'
        polygons, then the engine particles' centres), the polygons in drawing order (first and end
        index into the points, fill, outline) and the particles' colours (their centres: the last
        points).

        Every point goes through one :func:`_to_pixels` call (elementwise: the same values as a call
        per polygon) and each Box2D attribute is read once: with a frame every step, the overhead of
        small numpy calls is most of the renderer's cost (``python -m pipeline bench env``)."""
        world, polygons, start = [], [], 0
        for body in env.drawlist:
            local, fill, outline = self._local_polygons(body)
            (x, y), angle = body.position, body.angle
            cos, sin = np.cos(angle), np.sin(angle)
            rotation = np.array([[cos, sin], [-sin, cos]])
            for polygon in local:
                world.append(polygon @ rotation + (x, y))
                polygons.append((start, start + len(polygon), fill, outline))
                start += len(polygon)
        particles = env.particles
        colours = []
        if particles:
            world.append(np.array([tuple(p.position) for p in particles]))
            colours = particle_colors(np.array([p.ttl for p in particles]))
        if not world:
            return None, [], []
        return _to_pixels(np.concatenate(world) if len(world) > 1 else world[0]), polygons, colours

    def _draw(
        self,
        frame: np.ndarray,
        points: np.ndarray | None,
        polygons: list[tuple],
        colours: list[tuple[int, int, int]],
        origin: tuple[int, int] = (0, 0),
    ) -> None:
        """Draw what moves (from :meth:`_moving`), then the flags and the grid, over ``frame``: the
        window of the full frame whose top left pixel is ``origin`` (whole-pixel shifts rasterize alike)."""
        if points is not None:
            points = points - (np.array(origin, dtype=np.int32) << SUBPIXEL_BITS)
            for (x, y), colour in zip(points[len(points) - len(colours) :].tolist(), colours, strict=True):
                cv2.circle(frame, (x, y), PARTICLE_RADIUS, colour, -1, cv2.LINE_AA, SUBPIXEL_BITS)
            for first, end, fill, outline in polygons:
                polygon = [points[first:end]]
                cv2.fillPoly(frame, polygon, fill, cv2.LINE_AA, SUBPIXEL_BITS)
                cv2.polylines(frame, polygon, True, outline, 1, cv2.LINE_AA, SUBPIXEL_BITS)
        self._draw_static(frame, origin)  # Gymnasium draws the flags over everything but the grid

    def _draw_static(self, frame: np.ndarray, origin: tuple[int, int] = (0, 0)) -> None:
        """The flags and the grid (what stays within an episode, over the terrain), as :meth:`_draw`;
        a flag that cannot touch the window is not drawn (it would change no pixel of it)."""
        ox, oy = origin
        height, width = frame.shape[:2]
        shift = np.array(origin, dtype=np.int32) << SUBPIXEL_BITS
        for ((px, py), (tx, ty), cloth), (low, high) in zip(self._flags, self._flag_boxes, strict=True):
            if high[0] < ox or high[1] < oy or low[0] >= ox + width or low[1] >= oy + height:
                continue
            cv2.line(frame, (px - ox, py - oy), (tx - ox, ty - oy), FLAG_POLE, 1)
            cv2.fillPoly(frame, [cloth - shift], FLAG, cv2.LINE_AA, SUBPIXEL_BITS)
        if self.grid:
            for column in range(1, len(COLUMNS)):
                x = round(column * FRAME_W / len(COLUMNS)) - ox
                if 0 <= x < width:
                    frame[:, x] = GRID
            for row in range(1, len(ROWS)):
                y = round(row * FRAME_H / len(ROWS)) - oy
                if 0 <= y < height:
                    frame[y, :] = GRID

    def __call__(self, env: LunarLander) -> np.ndarray:
        """A new ``uint8`` array of shape :data:`FRAME_SHAPE` showing the env's current state."""
        frame = self.background(env).copy()
        self._draw(frame, *self._moving(env))
        return frame

    def downsampled(self, env: LunarLander, factor: int) -> np.ndarray:
        """The frame area-averaged ``factor`` times smaller, as the image encoder's first step does,
        byte for byte (a test checks it), without drawing or averaging the whole frame.

        Only the lander, its legs and the engine particles move within an episode. The rest of the
        frame (sky, ground, flags, grid) is averaged once per episode; each call draws the moving
        things into a window of whole ``factor`` x ``factor`` blocks around them, and replaces those
        blocks only. Area averaging by a whole factor is the mean of each block, so the other blocks
        are those of the full frame.
        """
        if factor == 1 or FRAME_H % factor or FRAME_W % factor:
            return area_downsample(self(env), factor)
        background = self.background(env)
        small_static = self._small_static.get(factor)
        if small_static is None:
            static = background.copy()
            self._draw_static(static)
            small_static = self._small_static[factor] = area_downsample(static, factor)
        small = small_static.copy()
        points, polygons, colours = self._moving(env)
        if points is None:
            return small
        # The window: whole blocks around what moves (with the margin its edges reach), inside the
        # frame, so that where anything crosses the window's edge it crosses the frame's there too.
        whole = points >> SUBPIXEL_BITS
        (lx, ly), (hx, hy) = (whole.min(axis=0) - DRAW_MARGIN).tolist(), (whole.max(axis=0) + DRAW_MARGIN).tolist()
        while True:
            x0, y0 = max(lx, 0) // factor * factor, max(ly, 0) // factor * factor
            x1, y1 = min((hx // factor + 1) * factor, FRAME_W), min((hy // factor + 1) * factor, FRAME_H)
            # A flag blends with what is under it: the window holds the whole flag, or none of it.
            reached = [
                ((fx0, fy0), (fx1, fy1))
                for (fx0, fy0), (fx1, fy1) in self._flag_boxes
                if fx0 < x1 and x0 <= fx1 and fy0 < y1 and y0 <= fy1 and (fx0 < lx or fy0 < ly or fx1 > hx or fy1 > hy)
            ]
            if not reached:
                break
            for (fx0, fy0), (fx1, fy1) in reached:
                lx, ly, hx, hy = min(lx, fx0), min(ly, fy0), max(hx, fx1), max(hy, fy1)
        if x0 >= x1 or y0 >= y1:  # everything that moves is off screen
            return small
        window = background[y0:y1, x0:x1].copy()
        self._draw(window, points, polygons, colours, (x0, y0))
        small[y0 // factor : y1 // factor, x0 // factor : x1 // factor] = area_downsample(window, factor)
        return small
