# Each stage: its script, the package modules it imports (directly or through the env), the
# params it reads, and the one folder it owns. `dvc dag` draws the graph.
stages:
  collect:
    cmd: python -m pipeline.stages.collect
    deps:
      - pipeline/stages/collect.py
      - pipeline/stages/paths.py
      - pipeline/__init__.py
      - pipeline/env.py
      - pipeline/reward.py
      - pipeline/render.py
      - pipeline/pilot.py
      - pipeline/regions.py
      - pipeline/lexicon.py
      - pipeline/suites.py
      - pipeline/params.py
      - pipeline/datasets.py
      - pipeline/data/lexicon.json
      - pipeline/data/suites.json
    params:
      - seed
      - collect.episodes
      - collect.frames_per_region
      - collect.frame_every
      - collect.noise
      - collect.routes
    outs:
      - data/raw

  pairs:
    cmd: python -m pipeline.stages.pairs
    deps:
      - pipeline/stages/pairs.py
      - pipeline/stages/paths.py
      - pipeline/lexicon.py
      - pipeline/regions.py
      - pipeline/params.py
      - pipeline/datasets.py
      - pipeline/data/lexicon.json
      - data/raw/frames.parquet
    params:
      - seed
      - pairs.languages
      - pairs.per_language
      - pairs.split
    outs:
      - data/pairs

  data_report:
    cmd: python -m pipeline.stages.data_report
    deps:
      - pipeline/stages/data_report.py
      - pipeline/stages/paths.py
      - pipeline/fonts.py
      - pipeline/lexicon.py
      - pipeline/params.py
      - pipeline/datasets.py
      - data/raw
      - data/pairs
    params:
      - seed
      - pairs.languages
      - data_report.samples
    outs:
      - reports/data:
          cache: false

  train_encoders:
    cmd: python -m pipeline.stages.train_encoders
    deps:
      - pipeline/stages/train_encoders.py
      - pipeline/stages/paths.py
      - pipeline/encoders.py
      - pipeline/lexicon.py
      - pipeline/params.py
      - pipeline/datasets.py
      - data/raw
      - data/pairs
    params:
      - seed
      - encoders.embedding_dim
      - encoders.downsample
      - encoders.epochs
      - encoders.batch_size
      - encoders.learning_rate
      - encoders.margin
      - encoders.patience
    outs:
      - models/encoders
      - reports/encoders:
          cache: false

  embedding_report:
    cmd: python -m pipeline.stages.embedding_report
    deps:
      - pipeline/stages/embedding_report.py
      - pipeline/stages/paths.py
      - pipeline/encoders.py
      - pipeline/fonts.py
      - pipeline/lexicon.py
      - pipeline/params.py
      - pipeline/datasets.py
      - data/raw
      - data/pairs
      - models/encoders
    params:
      - seed
      - pairs.languages
    outs:
      - reports/embeddings:
          cache: false

metrics:
  - reports/embeddings/metrics.json
  - reports/encoders/metrics.json

plots:
  - encoder loss (paper Figure 6):
      template: linear
      x: step
      y:
        reports/encoders/plots/metrics/train/loss.tsv: loss
        reports/encoders/plots/metrics/validation/loss.tsv: loss
      x_label: epoch
      y_label: cosine embedding loss
