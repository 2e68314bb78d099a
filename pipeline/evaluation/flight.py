"""Fly a trained agent on one instruction, and draw the flight as an animated GIF.

``python -m pipeline fly "<instruction>"`` (``pipeline.cli``) and the report's GIFs use this.
The GIF shows the 200 x 300 frames the agent's CNN sees, under them the instruction in its own
scripts: waypoints reached in grey, the current target highlighted, the rest in white.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from itertools import pairwise
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from pipeline.embedding.guidance import make_guided_env
from pipeline.evaluation.evaluate import SLIP_STEPS, PathKeeping
from pipeline.grid.regions import GOAL_REGION, REGIONS
from pipeline.grid.routes import neighbours
from pipeline.lander.env import AWAY_REGIONS
from pipeline.lander.episodes import EpisodeResult, run_episode
from pipeline.language.fonts import font_for
from pipeline.language.lexicon import Instruction, Waypoint
from pipeline.language.suites import training_routes

GIF_EVERY = 3  # env steps per GIF frame: 50 FPS / 3, played at 60 ms a frame, is real time
GIF_FRAME_MS = 1000 * GIF_EVERY // 50
CAPTION_FONT_SIZE = 14
CAPTION_PADDING = 4
CAPTION_BACKGROUND = (24, 24, 32)
REACHED_COLOR, TARGET_COLOR, AHEAD_COLOR = (110, 110, 120), (255, 215, 0), (235, 235, 235)
ARROW = ", "


def trained_legs(record: dict) -> frozenset[tuple[str, str]]:
    """The legs (region to region) that an agent's curriculum trains, read from its ``agent.json``:
    a generated curriculum's routes step between any neighbours; the paper's nine routes fly their
    own legs, and with ``away_start`` also the legs from a region of the top or middle row to each
    of their waypoints (``pipeline.lander.env``)."""
    if record.get("generated") is not None:
        return frozenset((a, b) for a in REGIONS if a != GOAL_REGION for b in neighbours(a))
    routes = training_routes()
    legs = {leg for route in routes for leg in pairwise(route)}
    if record.get("away_start", 0.0) > 0:
        legs |= {(a, b) for route in routes for b in route for a in AWAY_REGIONS if a != b}
    return frozenset(legs)


def untrained_parts(record: dict, path: Instruction) -> list[str]:
    """The regions and legs of ``path`` that the agent of ``record`` never trained on, in words."""
    legs = trained_legs(record)
    regions = {region for leg in legs for region in leg}
    parts = [region for region in dict.fromkeys(path.regions) if region not in regions]
    parts += [f"{a} -> {b}" for a, b in dict.fromkeys(pairwise(path.regions)) if (a, b) not in legs]
    return parts


@dataclass
class Flight:
    """One flown episode: its result, the waypoints in the order reached, and (maybe) its frames."""

    result: EpisodeResult
    reached: list[tuple[int, Waypoint]] = field(default_factory=list)
    """(env step, waypoint) for each waypoint reached after the start."""
    frames: list[tuple[np.ndarray, int]] = field(default_factory=list)
    """(RGB frame, waypoints reached at that step) every ``GIF_EVERY`` steps, when recorded."""
    off_path_steps: int = 0
    longest_stray: int = 0
    """The longest run of steps off the path outside the leg's box (``pipeline.evaluation.evaluate.PathKeeping``)."""

    @property
    def faithful(self) -> bool:
        """A success that kept to the path, as the evaluation counts it (``pipeline.evaluation.evaluate``)."""
        return self.result.success and self.longest_stray <= SLIP_STEPS

    @property
    def outcome(self) -> str:
        r = self.result
        if r.success:
            return "success: every waypoint reached in order and a landing on the pad that held"
        if r.crashed:
            return "crashed (body hit the ground or the lander left the screen)"
        if r.steps >= 1000:
            return "time limit (1000 steps) reached"
        return "came to rest without a successful landing"


def fly(
    model,
    guidance,
    path: Instruction,
    seed: int | None = None,
    record_frames: bool = False,
    on_waypoint: Callable[[int, Waypoint], None] | None = None,
) -> Flight:
    """Fly ``model`` (an SB3 model trained on guided observations) on ``path``, deterministically."""
    env = make_guided_env(sorted(set(path.languages)), guidance)
    lander = env.unwrapped
    reached: list[tuple[int, Waypoint]] = []
    frames: list[tuple[np.ndarray, int]] = []
    state = {"step": -1, "reached": 1}
    keeping = PathKeeping(path.regions)

    def on_step(info: dict) -> None:
        keeping(info)
        state["step"] += 1
        while state["reached"] < info["waypoints_reached"]:
            waypoint = path.waypoints[state["reached"]]
            state["reached"] += 1
            reached.append((state["step"], waypoint))
            if on_waypoint is not None:
                on_waypoint(state["step"], waypoint)
        if record_frames and state["step"] % GIF_EVERY == 0:
            frames.append((lander.render(), info["waypoints_reached"]))

    result = run_episode(
        env,
        lambda observation: model.predict(observation, deterministic=True)[0],
        seed=seed,
        instruction=path,
        record_trajectory=True,
        on_step=on_step,
    )
    if record_frames:  # the last frame, whatever its step
        frames.append((lander.render(), result.waypoints_reached))
    env.close()
    return Flight(result, reached, frames, keeping.off_path_steps, keeping.longest_stray)


def _caption_lines(path: Instruction, width: int) -> list[list[tuple[str, str, int]]]:
    """The instruction laid out in lines of ``(text, language, waypoint index)`` that fit ``width``."""
    lines: list[list[tuple[str, str, int]]] = [[]]
    used = 0
    measure = ImageDraw.Draw(Image.new("RGB", (1, 1)))
    for index, waypoint in enumerate(path.waypoints):
        text = waypoint.text + (ARROW if index < len(path) - 1 else "")
        size = measure.textlength(text, font=font_for(waypoint.language, CAPTION_FONT_SIZE))
        if used and used + size > width - 2 * CAPTION_PADDING:
            lines.append([])
            used = 0
        lines[-1].append((text, waypoint.language, index))
        used += size
    return lines


def flight_images(flight: Flight, path: Instruction, title: str = "") -> list[Image.Image]:
    """The flight's frames with the instruction (and ``title``) drawn under each."""
    if not flight.frames:
        raise ValueError("the flight has no frames: fly it with record_frames=True")
    height, width = flight.frames[0][0].shape[:2]
    lines = _caption_lines(path, width)
    line_height = CAPTION_FONT_SIZE + 8  # Indic scripts need room above and below
    caption = (len(lines) + bool(title)) * line_height + 2 * CAPTION_PADDING
    images = []
    for frame, reached in flight.frames:
        image = Image.new("RGB", (width, height + caption), CAPTION_BACKGROUND)
        image.paste(Image.fromarray(frame), (0, 0))
        draw = ImageDraw.Draw(image)
        y = height + CAPTION_PADDING
        if title:
            draw.text((CAPTION_PADDING, y), title, font=font_for("en", CAPTION_FONT_SIZE - 2), fill=AHEAD_COLOR)
            y += line_height
        for line in lines:
            x = CAPTION_PADDING
            for text, language, index in line:
                color = REACHED_COLOR if index < reached else TARGET_COLOR if index == reached else AHEAD_COLOR
                if reached >= len(path) and index == len(path) - 1:
                    color = TARGET_COLOR  # complete: the pad is still where it must land
                font = font_for(language, CAPTION_FONT_SIZE)
                draw.text((x, y), text, font=font, fill=color)
                x += draw.textlength(text, font=font)
            y += line_height
        images.append(image)
    return images


def current_umask() -> int:
    """The process's umask (read by setting it, then set back at once)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_gif(images: list[Image.Image], file: str | Path) -> None:
    """An endlessly looping GIF that plays the frames in real time (one palette for all frames)."""
    palette = images[len(images) // 2].quantize(colors=64, method=Image.Quantize.MEDIANCUT)
    frames = [image.quantize(palette=palette, dither=Image.Dither.NONE) for image in images]
    file = Path(file)
    # Written beside the file and renamed over it: a reader never sees half a GIF, nor two writers' mix.
    descriptor, name = tempfile.mkstemp(prefix=f".{file.name}.", suffix=".partial", dir=file.parent)
    os.close(descriptor)
    partial = Path(name)
    partial.chmod(0o666 & ~current_umask())  # mkstemp's 0600 is for secrets: a GIF gets the mode open() gives
    try:
        frames[0].save(
            partial,
            format="GIF",
            save_all=True,
            append_images=frames[1:],
            duration=GIF_FRAME_MS,
            loop=0,
            optimize=False,
            disposal=1,
        )
        os.replace(partial, file)
    finally:
        partial.unlink(missing_ok=True)
