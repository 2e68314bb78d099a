"""The modified Lunar Lander: terrain, the 200x300 frame, the paper's reward, the env, the scripted
pilot, the episode loop and the training-only reward shaping."""
