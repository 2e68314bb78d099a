"""Training agents: the algorithm registry, the pilot's warm-up, the vectorised training envs and
their worker processes, callbacks, resumable checkpoints, saving and loading agents, shipping them."""
