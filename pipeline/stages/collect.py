"""Stage ``collect``: the scripted pilot flies paths; balanced frames per region go to ``data/raw/``.

Outputs: ``data/raw/frames/NNNNN.png`` (200 x 300 RGB, rendered by the environment exactly as at
RL time) and ``data/raw/frames.parquet`` (one row per frame: region label, lander state, where it
came from; schema ``pipeline.embedding.datasets.FRAMES_SCHEMA``).

Two passes keep it cheap and balanced: the first flies every episode and lists candidate steps
by region (every ``frame_every``-th step with the lander on screen and at least
``boundary_margin`` from every region border, so that no label is a matter of a pixel);
``frames_per_region`` of each region's candidates are drawn at random; the second pass replays
the episodes that hold a drawn step (same seeds, so the same flight) and renders only those.
"""

from __future__ import annotations

import shutil
from collections import defaultdict
from pathlib import Path

import cv2
import gymnasium as gym
import numpy as np
import pyarrow as pa
from tqdm import tqdm

import pipeline  # noqa: F401  (registers GuidedLunarLander-v0)
from pipeline.config.params import CollectParams, load_params
from pipeline.core import outputs
from pipeline.core.errors import PipelineError
from pipeline.embedding.datasets import FRAMES_SCHEMA, write_table
from pipeline.grid.regions import REGIONS, WORLD_H, WORLD_W, distance_to_border
from pipeline.lander.pilot import ScriptedPilot
from pipeline.language.lexicon import default_lexicon
from pipeline.stages import run_stage


class CollectionError(PipelineError, RuntimeError):
    """The flights did not give enough frames of some region."""


def episode_seeds(seed: int, episodes: int) -> np.ndarray:
    """(env seed, pilot seed) per episode, drawn from the pipeline's seed."""
    return np.random.default_rng(seed).integers(0, 2**31 - 1, size=(episodes, 2))


def fly(route, env_seed: int, pilot_seed: int, params: CollectParams, wanted=None):
    """Fly one episode; yield ``(step, observation, env)`` at candidate steps (or at ``wanted`` ones).

    A candidate step is every ``frame_every``-th one with the lander on screen and at least
    ``boundary_margin`` from every region border.
    """
    env = gym.make("GuidedLunarLander-v0", render_mode="rgb_array")
    pilot = ScriptedPilot(noise=params.noise, seed=int(pilot_seed))
    env.reset(seed=int(env_seed), options={"instruction": route})
    lander = env.unwrapped
    step = 0
    while True:
        observation, _, terminated, truncated, _ = env.step(pilot.act(lander))
        step += 1
        if step % params.frame_every == 0 and (wanted is None or step in wanted):
            x, y = lander.lander.position
            on_screen = 0.0 <= x <= WORLD_W and 0.0 <= y <= WORLD_H
            if on_screen and distance_to_border(x, y) >= params.boundary_margin:
                yield step, observation, env
        if terminated or truncated:
            break
    env.close()


def collect(params: CollectParams, seed: int, out: Path) -> pa.Table:
    """Fly, sample and write the frames; return the index table."""
    lexicon = default_lexicon()
    routes = [lexicon.parse(r) for r in params.routes]
    seeds = episode_seeds(seed, params.episodes)

    candidates: dict[str, list[tuple[int, int]]] = defaultdict(list)  # region -> (episode, step)
    for episode in tqdm(range(params.episodes), desc="collect: flying", unit="episode"):
        route = routes[episode % len(routes)]
        for step, observation, env in fly(route, *seeds[episode], params):
            candidates[env.unwrapped.lander_state(observation).region].append((episode, step))

    short = {r: len(candidates[r]) for r in REGIONS if len(candidates[r]) < params.frames_per_region}
    if short:
        raise CollectionError(
            f"after {params.episodes} episodes these regions have fewer than collect.frames_per_region="
            f"{params.frames_per_region} candidate frames: {short}; raise collect.episodes, lower "
            "collect.frame_every, or add collect.routes that visit them"
        )
    rng = np.random.default_rng([seed, 1])
    chosen: dict[int, dict[int, str]] = defaultdict(dict)  # episode -> step -> region
    for region in REGIONS:
        pool = candidates[region]
        for index in sorted(rng.choice(len(pool), size=params.frames_per_region, replace=False)):
            episode, step = pool[index]
            chosen[episode][step] = region

    if out.exists():
        shutil.rmtree(out)
    (out / outputs.FRAMES_DIR).mkdir(parents=True)
    rows = []
    total = sum(len(steps) for steps in chosen.values())
    with tqdm(total=total, desc="collect: rendering", unit="frame") as bar:
        for episode in sorted(chosen):
            route = routes[episode % len(routes)]
            wanted = chosen[episode]
            for step, observation, env in fly(route, *seeds[episode], params, wanted):
                lander = env.unwrapped
                state = lander.lander_state(observation)
                if state.region != chosen[episode][step]:
                    raise RuntimeError(f"episode {episode} did not replay identically (step {step})")
                frame_id = len(rows)
                file = f"{outputs.FRAMES_DIR}/{frame_id:05d}.png"
                ok, png = cv2.imencode(".png", cv2.cvtColor(env.render(), cv2.COLOR_RGB2BGR))
                assert ok
                (out / file).write_bytes(png.tobytes())
                sensors = observation.tolist()
                rows.append(
                    {
                        "frame_id": frame_id,
                        "file": file,
                        "region": state.region,
                        "x": state.x,
                        "y": state.y,
                        "sensor_x": sensors[0],
                        "sensor_y": sensors[1],
                        "velocity_x": sensors[2],
                        "velocity_y": sensors[3],
                        "angle": sensors[4],
                        "angular_velocity": sensors[5],
                        "left_leg_contact": bool(sensors[6]),
                        "right_leg_contact": bool(sensors[7]),
                        "engine_particles": len(lander.particles),
                        "episode": episode,
                        "step": step,
                        "env_seed": int(seeds[episode][0]),
                        "route": route.instruction,
                    }
                )
                bar.update()
    table = pa.Table.from_pylist(rows, schema=FRAMES_SCHEMA)
    write_table(table, out / outputs.FRAMES_INDEX.name, FRAMES_SCHEMA)
    return table


def main() -> None:
    params = load_params()
    with outputs.replacing(outputs.RAW) as (raw,):
        table = collect(params.collect, params.seed, raw)
    print(f"collect: {table.num_rows} frames in {outputs.RAW / outputs.FRAMES_DIR}, index {outputs.FRAMES_INDEX}")


if __name__ == "__main__":
    run_stage(main)
