"""Experiments on many machines: a grid of ``dvc exp run`` overrides, each run as one task on a Ray
cluster that pushes its experiment, then pulled back and compared here (``python -m pipeline sweep``).

- :mod:`pipeline.cluster.grid`: the grid of overrides (``-S seed=10,11 -S algo=sac,ppo``), its
  experiments' names, and their params checked before any task starts;
- :mod:`pipeline.cluster.task`: one experiment on a worker (a clean clone of the sweep's commit,
  ``dvc exp run``, ``dvc exp push``), with its progress;
- :mod:`pipeline.cluster.sweep`: the sweep itself (what is pushed already, the tasks and their
  retries, the progress lines, the pull and the summary).
"""
