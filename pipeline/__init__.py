"""Text-guided reinforcement learning on Lunar Lander with commands in Dravidian languages.

Importing the package registers ``GuidedLunarLander-v0`` with Gymnasium.
"""

import gymnasium

__version__ = "0.1.0"

MAX_EPISODE_STEPS = 1000  # LunarLander's own time limit

if "GuidedLunarLander-v0" not in gymnasium.registry:
    gymnasium.register(
        id="GuidedLunarLander-v0",
        entry_point="pipeline.lander.env:GuidedLunarLander",
        max_episode_steps=MAX_EPISODE_STEPS,
    )
