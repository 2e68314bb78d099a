# One seed drives every random source of the pipeline.
seed: 0

collect:
  episodes: 600          # scripted-pilot episodes, cycling through the routes
  frames_per_region: 300 # balanced: 2,700 frames for the 3,504 pairs
  frame_every: 3         # candidate frames every 3rd step (0.06 s apart)
  noise: 0.3             # pilot action noise: varied positions, tilts and flames
  boundary_margin: 0.3   # world units (4.5 px) kept from region borders: no ambiguous labels
  routes:
    # the 9 training routes of paper Table 6
    - top center, middle center, bottom center
    - top center, top right, middle right, middle center, bottom center
    - top center, top right, middle center, bottom center
    - top center, top left, middle left, middle center, bottom center
    - top center, middle left, bottom center
    - top center, middle right, bottom center
    - top center, top left, middle left, bottom center
    - top center, top left, middle center, bottom center
    - top center, top right, middle right, bottom center
    # tours through bottom left and bottom right, which no paper path visits
    - top center, top left, middle left, bottom left, bottom center
    - top center, top right, middle right, bottom right, bottom center
    - top center, middle left, bottom left, middle left, middle center, bottom center
    - top center, middle right, bottom right, middle right, middle center, bottom center

pairs:
  languages: [en, te, ta, ml]
  per_language: 876      # the paper's count: 3,504 pairs in all
  split: {train: 0.7, validation: 0.15, test: 0.15}

data_report:
  samples: 16

encoders:
  embedding_dim: 10      # the paper's
  downsample: 4          # the CNN area-pools the 200x300 frame to 50x75 first
  epochs: 600            # the paper's (an upper bound: early stopping)
  batch_size: 64         # the paper's
  learning_rate: 1.0e-4  # the paper's (Adam)
  margin: 0.0            # CosineEmbeddingLoss margin
  patience: 50           # epochs without a better validation loss before stopping
