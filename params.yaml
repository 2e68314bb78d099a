# One seed drives every random source of the pipeline.
seed: 0

collect:
  episodes: 260          # scripted-pilot episodes, cycling through the routes
  frames_per_region: 100 # balanced: 900 frames in all
  frame_every: 5         # candidate frames every 5th step (0.1 s apart)
  noise: 0.3             # pilot action noise: varied positions, tilts and flames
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
