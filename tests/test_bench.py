"""The benchmarks run and report every variant (their numbers are measured, not tested)."""

import re

from pipeline.results.bench import bench_agents, bench_env, bench_evaluate

# PPO's envs in one process and in the default params' 2 env workers (``ppo.workers``).
PPO_WHERE = ("in the learner's process", "in 2 env worker processes")


def test_env_benchmark_reports_each_variant_with_its_ratio():
    table = bench_env(steps=20, rounds=1)
    rows = {line.split("|")[1].strip(): line for line in table.splitlines() if line.startswith("| ")}
    for name in [
        "LunarLanderContinuous-v3 (plain)",
        "GuidedLunarLander-v0, no frames",
        "GuidedLunarLander-v0, no frames, engine particles",
        "GuidedLunarLander-v0 + 200x300 frame (OpenCV)",
        "GuidedLunarLander-v0 + Gymnasium render + resize",
    ]:
        assert re.fullmatch(r"\| .+ \| [\d,]+ \| \d+\.\d\d \|", rows[name]), rows.get(name)
    assert rows["LunarLanderContinuous-v3 (plain)"].endswith("| 1.00 |")
    assert re.fullmatch(r"\| speed-up \| \d+\.\dx \|", rows["speed-up"])


def test_agents_benchmark_reports_each_variant_with_its_ratio(tmp_path):
    table = bench_agents(steps=30, sac_steps=20, n_envs=2, rounds=1, encoders=str(tmp_path))
    rows = {line.split("|")[1].strip(): line for line in table.splitlines() if line.startswith("| ")}
    for name in [
        "LunarLanderContinuous-v3 (plain)",
        "guided + embeddings, 1 env",
        "guided + embeddings, 2 envs (batched CNN)",
        *(
            f"{algo} {backend}, {where}"
            for algo in ("sac", "ddpg")
            for backend in ("sb3", "sbx")
            for where in ("LunarLanderContinuous-v3", "guided observations, 4 env(s)")
        ),
        *(f"guided + embeddings, 16 envs (PPO's), {where}" for where in PPO_WHERE),
        "sb3, LunarLanderContinuous-v3",
        *(f"sb3, guided observations (batched CNN), {where}" for where in PPO_WHERE),
        "sb3, guided observations, a cheaper CNN (untrained: 10x downsampled, channels [8, 16, 16]), "
        "in 2 env worker processes",
    ]:
        assert re.fullmatch(r"\| .+ \| [\d,.]+ \| \d+\.\d\d \|", rows[name]), rows.get(name)
    assert "1 thread(s), as training" in table
    last = table.splitlines()[-3:]
    assert re.fullmatch(r"ddpg guided / sb3 ddpg plain: \d+\.\d\d", last[0])
    assert re.fullmatch(r"ppo guided / sb3 ppo plain: \d+\.\d\d", last[1])
    assert re.fullmatch(r"sac guided / sb3 sac plain: \d+\.\d\d", last[2])
    parts = ["env step (physics, waypoints, reward)", "frame drawn downsampled to 50x75", "to tensor"]
    parts += ["CNN forward", "text embedding (cache)", "28-dim observation"]
    costs = {name: float(rows[name].split("|")[2].replace(",", "")) for name in [*parts, "all"]}
    assert all(costs[part] >= 0 for part in parts) and costs["CNN forward"] > 0
    assert abs(sum(costs[part] for part in parts) - costs["all"]) <= len(parts)  # each row rounded
    ceiling = re.search(r"a batch of 16 frames costs ([\d,]+) us a frame .* the ratio would be (\d\.\d\d)\.", table)
    assert ceiling and float(ceiling[1].replace(",", "")) > 0 and 0 < float(ceiling[2]) < 1
    cheaper = re.search(r"\(([\d,]+) us with the cheaper one\)", table)
    assert cheaper and float(cheaper[1].replace(",", "")) > 0
    # The workers' compute within PPO's envs' step, and PPO's ratio had the envs' step taken only that.
    workers = re.search(
        r"PPO's 2 env workers computed ([\d,]+), ([\d,]+) us of each env step's ([\d,]+) in the envs' step .* "
        r"PPO's guided ratio would be (\d+\.\d\d); had each worker stepped its share as fast as the learner's "
        r"process steps all 16 envs \(([\d,]+) us an env step\), with no waiting at all, (\d+\.\d\d)\.",
        table,
    )
    assert workers, table
    first, second, stepping, ratio, alone, even = (float(x.replace(",", "")) for x in workers.groups())
    assert 0 < first <= stepping and 0 < second <= stepping and ratio > 0 and alone > 0 and even > 0
    assert stepping == float(rows["guided, in 2 env worker processes"].split("|")[4].replace(",", ""))
    assert alone == float(rows["guided, in the learner's process"].split("|")[4].replace(",", ""))
    # PPO's phases: the envs' step within collecting, collecting and training within all of learn.
    for name in [
        "SB3 on the plain lander",
        *(f"guided, {where}" for where in PPO_WHERE),
        "guided, the cheaper CNN, in 2 env worker processes",
    ]:
        whole, collecting, stepping, training = (float(x.replace(",", "")) for x in rows[name].split("|")[2:6])
        assert 0 < stepping <= collecting and training > 0, rows[name]
        assert collecting + training <= whole + 2, rows[name]


def test_evaluate_benchmark_flies_both_ways_and_reports_the_ratio(tmp_path):
    table = bench_evaluate(episodes=2, rounds=1, encoders=str(tmp_path / "encoders"), agents=str(tmp_path))
    rows = {line.split("|")[1].strip(): line for line in table.splitlines() if line.startswith("| ")}
    for name in ["1 at a time", "16 at once (batched frames and actions)"]:
        assert re.fullmatch(r"\| .+ \| [\d,.]+ \| \d+\.\d\d \|", rows[name]), rows.get(name)
    assert "an untrained SAC model" in table and "9 episodes of the telugu seen suite" in table
    assert re.fullmatch(r"evaluate 16 at once / 1 at a time: \d+\.\d\d", table.splitlines()[-1])


def test_untrained_encoders_of_a_benchmark_are_removed_when_it_exits(tmp_path):
    # A benchmark without trained encoders times a temporary untrained set: it must not pile up in /tmp.
    import os
    import subprocess
    import sys

    script = "from pipeline.results.bench import _scratch_encoders; import os; print(os.listdir(_scratch_encoders()))"
    in_tmp_path = {**os.environ, "TMPDIR": str(tmp_path)}
    shown = subprocess.run([sys.executable, "-c", script], env=in_tmp_path, capture_output=True, text=True, check=True)
    assert "weights.pt" in shown.stdout  # it was there while the process ran
    assert list(tmp_path.iterdir()) == []
