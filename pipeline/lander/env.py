"""``GuidedLunarLander-v0``: Lunar Lander that must fly a path of regions given in words."""

from __future__ import annotations

from collections.abc import Sequence
from itertools import pairwise

import numpy as np
from Box2D.b2 import edgeShape
from gymnasium.envs.box2d.lunar_lander import FPS, LunarLander
from gymnasium.utils import EzPickle

from pipeline.grid.regions import LANDED_Y, REGION_H, REGIONS, WORLD_H, WORLD_W, region_center
from pipeline.grid.routes import RouteGenerator
from pipeline.lander.render import FrameRenderer
from pipeline.lander.reward import LanderState, PaperReward, start_problem
from pipeline.language.lexicon import Instruction, Lexicon, default_lexicon
from pipeline.language.suites import PAPER_LANGUAGES, training_paths

TOP_MARGIN = REGION_H / 2  # the lander may rise this far above the screen before it counts as out
# Where a start away from the path may place the lander: the bottom row's centers can lie under the terrain.
AWAY_REGIONS = tuple(r for r in REGIONS if not r.startswith("bottom"))
PARTICLE_AGEING = 0.15  # life an engine particle loses per step (Gymnasium ages them in render())
# LunarLander's terrain rises to half the screen (6.6 units) at the sides, above the bottom row's top
# edge (4.44): bottom left and right were often too low to hover in. Away from the pad the terrain
# keeps its shape scaled down to at most this height, leaving those regions >= 2.4 units of air.
SIDE_TERRAIN_TOP = 2.0
# The terrain an env flies: this project's (the sides lowered) or LunarLander's own, to measure what
# the lowering does (``pipeline.results.terrain_effect``); training and evaluation fly the first.
LOWERED, LUNAR = "lowered", "lunar"
TERRAINS = (LOWERED, LUNAR)
LUNAR_TERRAIN_TOP = 0.99 * WORLD_H / 2  # the highest LunarLander's smoothed terrain can reach

PathSpec = str | Instruction | Sequence[str]


class GuidedLunarLander(LunarLander):
    r"""Continuous Lunar Lander that must pass through a path of screen regions, then land.

    ## Description
    The screen of Gymnasium's ``LunarLander`` (600 x 400 pixels, 20 x 13.3 world units) is split
    into a 3x3 grid of regions (``pipeline.grid.regions``). Each episode has a *path*: a sequence of
    regions written in words, one language per waypoint (English, Telugu, Tamil, Malayalam: the
    lexicon in ``pipeline/language/lexicon.json``). The lander starts in top center, must enter each
    waypoint's region in order, and land on the pad in bottom center. This is the environment of
    the paper "Improving Reinforcement Learning Agent Training using Text-based Guidance"; the
    details it leaves open are fixed here and marked *(choice)*.

    ## Paths
    ``paths`` is the catalogue ``reset`` draws from, uniformly at random. Each entry is an
    instruction string (``"top center, మధ్య కేంద్రం, கீழ் மையம்"``), a parsed
    :class:`~pipeline.language.lexicon.Instruction`, or a route of canonical region names that is written in each
    of ``languages``. By default the catalogue is the paper's 9 training routes written in each of
    ``languages`` (default: ``en, te, ta, ml``, 36 paths). ``reset(options={"instruction": ...})``
    flies the given instruction instead. Instructions are checked when given, before any physics
    runs: an invalid one raises :class:`~pipeline.language.lexicon.InstructionError`.

    With a ``generator`` (:class:`~pipeline.grid.routes.RouteGenerator`) each reset draws a fresh route
    instead, each waypoint in a language drawn from ``languages`` (the ``generated`` curriculum).

    ## Starting part way (training only)
    ``reset(options={"start": k})`` starts the episode at waypoint ``k`` (0 < k < last): the lander
    is placed at the center of that waypoint's region, with the usual random push, and the
    waypoints up to ``k`` count as reached, so that waypoint ``k + 1`` is the first target. With
    ``part_way`` > 0, that share of the resets without a ``start`` start at a waypoint drawn
    uniformly from those a path has between its first and its last (none for a path of two).

    ## Starting away from the path (training only)
    ``reset(options={"start": k, "origin": region})`` places the lander at the center of ``region``
    instead, a region of the top or middle row other than waypoint ``k``'s, and makes waypoint ``k``
    the first target (0 <= k <= last): the waypoints before it count as reached, and ``region``
    stands for the last reached waypoint's until the target is reached. With ``away_start`` > 0,
    that share of the resets without a ``start`` draw ``k`` uniformly from the path's waypoints and
    ``region`` uniformly from the allowed ones, so that every leg from those rows to a waypoint of
    the training paths is flown, upward legs and ``top center`` as a target included. Drawn after
    ``part_way`` (an episode started part way does not also start away).

    ## Action space
    ``Box(-1, 1, (2,), float32)``, LunarLander's continuous throttles: main engine (off below 0,
    50%..100% from 0 to 1) and lateral boosters (off within +-0.5).

    ## Observation space
    LunarLander's 8 sensors, ``Box(8,)``: position x, y, velocity x, y, angle, angular velocity, leg
    contacts. The path is not in the observation: the text and image embeddings that tell the
    agent where to go are added by a wrapper (``pipeline.embedding.guidance``).

    ## Rewards (``pipeline.lander.reward``; choices in docs/design.md)
    The target ``T`` is the next unreached waypoint. Each step:

    - **progress**, in one of two readings of the paper's words (``reward_reading``; *choice*, see
      docs/design.md): ``paper`` (default): -1 if the lander moved away from ``T``'s reference point
      (its region's center; the pad for the final waypoint) by more than 0.001 units, or is outside
      the leg's regions (``T``'s, the last reached waypoint's, and a diagonal leg's two corner
      regions); otherwise 0, hovering or resting on the pad included. ``strict``: 0 only if the
      lander moved closer by at least 0.001 units and is in the region of ``T`` or of the last
      reached waypoint; otherwise -1 (moved away, stood still, or deviated). At most -1 per step;
      measured to the target the step was flying to *(choice)*. ``info["reward_terms"]`` holds both
      (``progress``, ``progress_strict``), so that one flight is scored under each.
    - **tilt**: ``-(|angle| - 45°) / 45°`` per step beyond 45 degrees: -1 at 90 degrees, -3 upside
      down *(choice: the paper gives no formula)*.
    - **legs**: +100 for each leg on the pad, paid once the landing *holds*: every waypoint reached
      and both legs on the pad for 25 consecutive steps (0.5 s) *(choice)*. Read literally, the
      paper pays each leg on first touch, which makes a crash-landing worth +100 net (an agent finds
      that: docs/design.md); here a crash after touchdown earns no leg reward, so it scores -100
      against +200 for a soft landing.
    - **early landing**: -20, once per episode, when a leg touches the ground before every waypoint
      but the final one was reached. The episode goes on: the lander may lift off and resume the
      path *(choice)*.
    - **crash**: -100 when the body touches the ground or the lander leaves the screen
      (LunarLander's own rule, not in the paper).

    ## Terrain *(choice)*
    LunarLander's terrain rises up to half the screen height at the sides, above the bottom row's top
    edge, so that bottom left and bottom right often left no room to fly in. Here the terrain points
    away from the pad keep their random shape scaled down to at most ``SIDE_TERRAIN_TOP`` (2 world
    units): those regions keep at least 2.4 units of air above the ground on every map. The pad,
    its height and the physics are LunarLander's.

    ## Episode end
    - *success*: every waypoint reached in order and the landing holds (above); the episode ends
      there rather than waiting for Box2D to put the body to sleep, which would cost -1 per
      still-standing step *(choice)*;
    - *crash*: the body touches the ground;
    - *out of screen*: the lander's center leaves the screen sideways, or rises more than half a
      region height above the top *(choice: it starts at the top edge and the initial push may lift
      it a little)*;
    - *at rest*: Box2D puts the lander to sleep away from a successful landing;
    - *truncation*: 1000 steps (``TimeLimit`` added by ``gymnasium.make``).

    ## Info
    Every step: ``path`` (the instruction), ``target`` (its text, normalized), ``target_language``,
    ``target_region``, ``region`` (where the lander is), ``waypoints_reached`` (the start counts),
    ``path_length``, ``is_success`` (True only on the step a successful episode ends) and
    ``reward_terms`` (the reward by term).

    ## Rendering
    ``render_mode="rgb_array"``: ``render()`` returns the paper's 200 x 300 RGB frame with the grid
    (``pipeline.lander.render``), drawn with OpenCV, not pygame; ``render_downsampled(factor)`` the same
    frame area-averaged ``factor`` times smaller, as the image encoder sees it, drawn only where
    something moves. Engine particles (decoration only, no effect on the lander) exist only when a
    render mode is set, as in LunarLander; they age each step here, so rendering has no side effects.

    ## Arguments
    ``gym.make("GuidedLunarLander-v0", paths=None, languages=None, render_mode=None, generator=None,
    part_way=0.0, away_start=0.0, reward_reading="paper", terrain="lowered")``
    (``terrain="lunar"``: LunarLander's own terrain, for measuring what the lowering changes).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": FPS}

    def __init__(
        self,
        paths: Sequence[PathSpec] | None = None,
        languages: Sequence[str] | None = None,
        render_mode: str | None = None,
        lexicon: Lexicon | None = None,
        generator: RouteGenerator | None = None,
        part_way: float = 0.0,
        away_start: float = 0.0,
        reward_reading: str = "paper",
        terrain: str = LOWERED,
    ) -> None:
        if terrain not in TERRAINS:
            raise ValueError(f"terrain {terrain!r} is not one of {', '.join(TERRAINS)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode {render_mode!r} is not supported; use one of {self.metadata['render_modes']}"
            )
        super().__init__(render_mode=render_mode, continuous=True)
        EzPickle.__init__(
            self,
            paths=paths,
            languages=languages,
            render_mode=render_mode,
            lexicon=lexicon,
            generator=generator,
            part_way=part_way,
            away_start=away_start,
            reward_reading=reward_reading,
            terrain=terrain,
        )
        self.terrain = terrain
        for name, share in (("part_way", part_way), ("away_start", away_start)):
            if not 0.0 <= share <= 1.0:
                raise ValueError(f"{name} is a share of episodes, in [0, 1], not {share}")
        self.generator = generator
        self.part_way = part_way
        self.away_start = away_start
        self.lexicon = lexicon or default_lexicon()
        self.languages = self.lexicon.check_languages(languages or PAPER_LANGUAGES)
        if paths is None:
            self.paths = training_paths(self.languages, self.lexicon)
        else:
            self.paths = [p for spec in paths for p in self._as_paths(spec)]
            if not self.paths:
                raise ValueError("paths is empty: give at least one path, or None for the training paths")
        self.path: Instruction | None = None
        self.reward_fn = PaperReward(reward_reading)
        self._episode_started = False
        self._renderer = FrameRenderer()

    def _as_paths(self, spec: PathSpec) -> list[Instruction]:
        if isinstance(spec, Instruction):
            return [self.lexicon.path(spec.waypoints)]
        if isinstance(spec, str):
            return [self.lexicon.parse(spec)]
        if isinstance(spec, bytes | bytearray) or not isinstance(spec, Sequence):
            raise TypeError(
                f"an instruction is a str, an Instruction or a sequence of region names, not {type(spec).__name__}"
            )
        return [self.lexicon.make_path(list(spec), lang) for lang in self.languages]

    @property
    def progress(self):
        """The episode's :class:`~pipeline.lander.reward.PathProgress` (target, waypoints reached)."""
        return self.reward_fn.progress

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        options = options or {}
        instruction = options.get("instruction")
        chosen = self._as_paths(instruction)[0] if instruction is not None else None
        start, origin = options.get("start"), options.get("origin")
        if start is not None and (isinstance(start, bool) or not isinstance(start, int | np.integer)):
            raise TypeError(f"options['start'] is a waypoint index (int), not {type(start).__name__}")
        if origin is not None and start is None:
            raise ValueError("options['origin'] needs options['start']: the waypoint that is the first target")
        if origin is not None and origin not in AWAY_REGIONS:
            raise ValueError(f"origin {origin!r} is not a region to start away in: {', '.join(AWAY_REGIONS)}")
        if chosen is not None and start is not None:
            self._check_start(chosen, start, origin)
        self._episode_started = False  # LunarLander.reset takes one physics step of its own
        observation, _ = super().reset(seed=seed)
        if self.terrain == LOWERED:
            self._lower_side_terrain()
        if chosen is not None:
            self.path = chosen
        elif self.generator is not None:
            route = self.generator.draw(self.np_random)
            languages = [self.languages[int(i)] for i in self.np_random.integers(len(self.languages), size=len(route))]
            self.path = self.lexicon.make_path(route, languages)
        else:
            self.path = self.paths[int(self.np_random.integers(len(self.paths)))]
        if start is None:
            start = 0
            # Drawn only when asked for, so that shares of 0 leave the env's random stream as it was.
            if self.part_way > 0 and len(self.path) > 2 and self.np_random.random() < self.part_way:
                start = int(self.np_random.integers(1, len(self.path) - 1))
            elif self.away_start > 0 and self.np_random.random() < self.away_start:
                start = int(self.np_random.integers(len(self.path)))
                allowed = [r for r in AWAY_REGIONS if r != self.path.waypoints[start].region]
                origin = allowed[int(self.np_random.integers(len(allowed)))]
        else:
            self._check_start(self.path, start, origin)
        if origin is not None:
            observation = self._place_lander(*region_center(origin))
        elif start > 0:
            observation = self._place_lander(*region_center(self.path.waypoints[start].region))
        state = self.lander_state(observation)
        self.reward_fn.reset(self.path, state, start, origin)
        self._episode_started = True
        return observation, self._info(state, {}, success=False)

    @staticmethod
    def _check_start(path: Instruction, start: int, origin: str | None) -> None:
        problem = start_problem(path, start, origin)  # checked before any physics, as PathProgress will
        if problem is not None:
            raise ValueError(problem)

    def step(self, action):
        observation, _, _, _, _ = super().step(action)
        if not self._episode_started:
            return observation, 0.0, False, False, {}
        if self.render_mode is not None:
            for particle in self.particles:
                particle.ttl -= PARTICLE_AGEING
            self._clean_particles(False)
        state = self.lander_state(observation)
        outcome = self.reward_fn.step(state)
        info = self._info(state, outcome.terms.as_dict(), success=outcome.success)
        return observation, outcome.terms.total(self.reward_fn.reading), outcome.terminated, False, info

    def _lower_side_terrain(self) -> None:
        """Rebuild LunarLander's terrain with every point off the pad scaled by
        ``SIDE_TERRAIN_TOP / LUNAR_TERRAIN_TOP``: the same random draws, so the same shape and the same
        random stream; the pad and its flags stay where they are."""
        points = [p1 for p1, *_ in self.sky_polys] + [self.sky_polys[-1][1]]
        scale = SIDE_TERRAIN_TOP / LUNAR_TERRAIN_TOP
        points = [(x, y if self.helipad_x1 <= x <= self.helipad_x2 else y * scale) for x, y in points]
        self.world.DestroyBody(self.moon)
        self.moon = self.world.CreateStaticBody(shapes=edgeShape(vertices=[(0, 0), (WORLD_W, 0)]))
        self.sky_polys = []
        for p1, p2 in pairwise(points):
            self.moon.CreateEdgeFixture(vertices=[p1, p2], density=0, friction=0.1)
            self.sky_polys.append([p1, p2, (p2[0], WORLD_H), (p1[0], WORLD_H)])
        self.moon.color1 = self.moon.color2 = (0.0, 0.0, 0.0)

    def _place_lander(self, x: float, y: float) -> np.ndarray:
        """Move the lander and its legs, joints intact, so that its body is at ``(x, y)``; their
        velocities (the reset's random push) are kept. One physics step, as LunarLander's reset
        takes, gives the observation there."""
        dx, dy = x - self.lander.position[0], y - self.lander.position[1]
        for body in (self.lander, *self.legs):
            body.position = (body.position[0] + dx, body.position[1] + dy)
        return self.step(np.zeros(2, dtype=np.float32))[0]  # before _episode_started: physics only

    def lander_state(self, observation: np.ndarray) -> LanderState:
        """The reward's view of the lander (``observation`` is LunarLander's sensor vector)."""
        # Position from the sensors rather than Box2D: every SWIG attribute read costs a microsecond.
        sx, sy, _, _, angle, _, left, right = observation.tolist()
        x = sx * WORLD_W / 2 + WORLD_W / 2
        y = sy * WORLD_H / 2 + LANDED_Y
        contact = (left > 0.5, right > 0.5)
        on_pad = self.legs_on_pad() if left or right else (False, False)
        return LanderState(
            x=x,
            y=y,
            angle=angle,
            legs_contact=contact,
            legs_on_pad=on_pad,
            crashed=self.game_over,
            out_of_screen=abs(sx) >= 1.0 or y > WORLD_H + TOP_MARGIN,
            asleep=not self.lander.awake,
        )

    def legs_on_pad(self) -> tuple[bool, bool]:
        """Whether each leg touches the ground between the pad's flags."""
        x1, x2 = self.helipad_x1, self.helipad_x2
        return tuple(leg.ground_contact and x1 <= leg.position[0] <= x2 for leg in self.legs)

    def _info(self, state: LanderState, terms: dict, success: bool) -> dict:
        progress = self.reward_fn.progress
        target = progress.target
        return {
            "path": self.path.instruction,
            "target": target.text,
            "target_language": target.language,
            "target_region": target.region,
            "region": state.region,
            "waypoints_reached": progress.reached,
            "path_length": len(self.path),
            "is_success": success,
            "reward_terms": terms,
        }

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return super().render()  # Gymnasium's warning about the missing render mode
        return self._renderer(self)

    def render_downsampled(self, factor: int) -> np.ndarray:
        """The frame of ``render()`` area-averaged ``factor`` times smaller (what the image encoder
        sees first), byte for byte, drawn only where the lander and the particles are."""
        if self.render_mode is None:
            raise ValueError('render_downsampled needs the env made with render_mode="rgb_array"')
        return self._renderer.downsampled(self, factor)
