import cv2
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.box2d.lunar_lander import LunarLander

import pipeline  # noqa: F401
from pipeline.grid.regions import WORLD_H
from pipeline.lander.env import PARTICLE_AGEING
from pipeline.lander.pilot import ScriptedPilot
from pipeline.lander.render import FRAME_SHAPE, GRID, PIXELS_PER_UNIT, FrameRenderer

LANDER_COLOR = np.array((128, 102, 230))


def flown_env(seed: int, steps: int):
    """An env after ``steps`` steps of the (noisy) scripted pilot: lander in view, engines firing."""
    env = gym.make("GuidedLunarLander-v0", render_mode="rgb_array").unwrapped
    env.reset(seed=seed)
    pilot = ScriptedPilot(noise=0.3, seed=seed)
    for _ in range(steps):
        _, _, terminated, _, _ = env.step(pilot.act(env))
        assert not terminated
    return env


def differing_blobs(ours: np.ndarray, reference: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel difference, and the pixels inside a 3x3 block that all differ by over 64."""
    difference = np.abs(ours.astype(int) - reference.astype(int)).max(axis=-1)
    blobs = cv2.erode((difference > 64).astype(np.uint8), np.ones((3, 3), np.uint8))
    return difference, blobs


def test_frame_shape_and_dtype():
    frame = flown_env(0, 5).render()
    assert frame.shape == FRAME_SHAPE == (200, 300, 3)
    assert frame.dtype == np.uint8


def test_grid_lines_are_drawn_at_the_region_borders():
    env = flown_env(0, 1)
    with_grid, without = env.render(), FrameRenderer(grid=False)(env)
    for x in (100, 200):
        assert (with_grid[:, x] == GRID).all()
        assert not (without[:, x] == GRID).all()
    for y in (67, 133):
        assert (with_grid[y, :] == GRID).all()
    assert (np.delete(with_grid[:, 50], [67, 133], axis=0) != GRID).any(axis=-1).all()  # none mid-region


@pytest.mark.parametrize(("x", "y"), [(3.0, 10.0), (10.0, 7.0), (16.0, 5.5), (10.0, 12.0)])
def test_lander_is_drawn_where_its_position_says(x, y):
    env = flown_env(1, 1)
    for body in [env.lander, *env.legs]:  # move the lander and its legs together
        offset = body.position - env.lander.position
        body.position = (x + offset[0], y + offset[1])
    frame = FrameRenderer(grid=False)(env)
    mask = np.abs(frame.astype(int) - LANDER_COLOR).sum(axis=-1) < 30
    rows, cols = np.nonzero(mask)
    assert mask.sum() > 100  # a body of about 17 x 14 pixels plus legs
    assert cols.mean() == pytest.approx(x * PIXELS_PER_UNIT, abs=2.0)
    # The body's centroid sits a little above the body's origin (its polygon spans -10..+17 px).
    assert rows.mean() == pytest.approx((WORLD_H - y) * PIXELS_PER_UNIT, abs=4.0)


@pytest.mark.parametrize(("seed", "steps"), [(0, 10), (1, 60), (2, 150), (3, 250), (4, 350)])
def test_frame_depicts_the_same_scene_as_gymnasiums_render(seed, steps):
    """Compare with Gymnasium's 600 x 400 pygame frame, downsampled 2x by pixel area.

    The two rasterizers differ only along edges (antialiasing, sub-pixel placement): there a pixel
    can differ by up to the full range, but such differences form lines one or two pixels wide. So:
    no 3x3 block of pixels may differ by more than a quarter of the range (a missing, misplaced or
    miscoloured object of the lander's size would), under 2% of pixels may differ that much (the
    edges are about 300-600 of 60,000 pixels), and the mean difference stays under 2 grey levels.
    """
    env = flown_env(seed, steps)
    ours = FrameRenderer(grid=False)(env)
    for particle in env.particles:  # Gymnasium ages particles when it renders; we age them per step
        particle.ttl += PARTICLE_AGEING
    difference, blobs = differing_blobs(
        ours, cv2.resize(LunarLander.render(env), (300, 200), interpolation=cv2.INTER_AREA)
    )
    assert blobs.sum() == 0
    assert (difference > 64).mean() < 0.02
    assert difference.mean() < 2.0


@pytest.mark.parametrize("change", ["no lander", "lander moved 4 px", "other lander colour"])
def test_the_comparison_sees_a_wrong_lander(change):
    """The tolerance above is tight enough to see a lander that is missing, moved or recoloured."""
    env = flown_env(1, 60)
    reference = cv2.resize(LunarLander.render(env), (300, 200), interpolation=cv2.INTER_AREA)
    if change == "no lander":
        env.drawlist = []
    elif change == "lander moved 4 px":
        for body in env.drawlist:
            body.position = (body.position[0] + 4 / PIXELS_PER_UNIT, body.position[1])
    else:
        env.lander.color1 = (230, 102, 128)
    _, blobs = differing_blobs(FrameRenderer(grid=False)(env), reference)
    assert blobs.sum() > 0


def downsampled_flights(seed: int, steps: int):
    """Every state of a flight of the noisy pilot (odd seeds) or of random throttles (even seeds,
    which often leave the screen), with the env's frame and its downsampled frame."""
    env = gym.make("GuidedLunarLander-v0", render_mode="rgb_array").unwrapped
    env.reset(seed=seed)
    pilot, rng = ScriptedPilot(noise=0.5, seed=seed), np.random.default_rng(seed)
    for _ in range(steps):
        action = pilot.act(env) if seed % 2 else rng.uniform(-1, 1, 2).astype(np.float32)
        _, _, terminated, truncated, _ = env.step(action)
        yield env
        if terminated or truncated:
            env.reset()


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 5])
def test_the_downsampled_frame_is_the_area_average_of_the_frame_byte_for_byte(seed):
    """Drawing only the blocks around what moves gives the image encoder the very numbers that
    averaging the whole frame gives: landings by the flags (odd seeds), flights off screen (even)."""
    for env in downsampled_flights(seed, 400):
        full = cv2.resize(env.render(), (75, 50), interpolation=cv2.INTER_AREA)
        assert np.array_equal(env.render_downsampled(4), full)


def test_a_downsampled_frame_sees_a_moved_lander_and_a_new_terrain():
    env = flown_env(1, 60)
    before = env.render_downsampled(4)
    for body in env.drawlist:
        body.position = (body.position[0] + 8 / PIXELS_PER_UNIT, body.position[1])
    moved = env.render_downsampled(4)
    assert not np.array_equal(moved, before)
    assert np.array_equal(moved, cv2.resize(env.render(), (75, 50), interpolation=cv2.INTER_AREA))
    env.reset(seed=99)  # another episode: other terrain, cached anew
    assert np.array_equal(env.render_downsampled(4), cv2.resize(env.render(), (75, 50), interpolation=cv2.INTER_AREA))


@pytest.mark.parametrize("factor", [1, 2, 7])
def test_other_downsampling_factors_match_too(factor):
    """Factors that do not divide the frame (7) take the whole frame, as the encoder would."""
    for env in downsampled_flights(3, 60):
        size = (300 // factor, 200 // factor)
        expected = env.render() if factor == 1 else cv2.resize(env.render(), size, interpolation=cv2.INTER_AREA)
        assert np.array_equal(env.render_downsampled(factor), expected)


def test_downsampling_needs_a_render_mode():
    env = gym.make("GuidedLunarLander-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="rgb_array"):
        env.render_downsampled(4)
