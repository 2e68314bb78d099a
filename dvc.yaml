stages:
  collect:
    cmd: python -m pipeline.stages.collect
    deps:
      - pipeline/stages/collect.py
      - pipeline/env.py
      - pipeline/reward.py
      - pipeline/render.py
      - pipeline/pilot.py
      - pipeline/regions.py
      - pipeline/lexicon.py
      - pipeline/data/lexicon.json
      - pipeline/datasets.py
    params:
      - seed
      - collect
    outs:
      - data/raw

  pairs:
    cmd: python -m pipeline.stages.pairs
    deps:
      - pipeline/stages/pairs.py
      - pipeline/datasets.py
      - pipeline/lexicon.py
      - pipeline/data/lexicon.json
      - data/raw/frames.parquet
    params:
      - seed
      - pairs
    outs:
      - data/pairs

  data_report:
    cmd: python -m pipeline.stages.data_report
    deps:
      - pipeline/stages/data_report.py
      - pipeline/fonts.py
      - data/raw
      - data/pairs
    params:
      - seed
      - pairs.languages
      - data_report
    outs:
      - reports/data:
          cache: false
