"""The tables of the README and docs/ that quote results, each made by one function from what the
repository holds (the runs' records under ``reports/``, the terrain of the env), so that no table is
typed by hand: ``python -m pipeline compare --blocks`` says which differ from the pages (exit
status 1 if any), ``--blocks --write`` writes them. A test runs it on the repository.

A block is the text between ``<!-- name -->`` and ``<!-- /name -->`` of a page; :data:`BLOCKS`
names each one, its page and the function that makes it.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

from pipeline.config.params import ALGOS, PARAMS_FILE, Params, load_params
from pipeline.evaluation.policies import ABLATIONS
from pipeline.results.protocols import CONFIRMATION_SEEDS, confirmation_targets
from pipeline.results.runs import CompareError, kept_agents, run_folders
from pipeline.results.summaries import paired_summary, per_path_summary, zero_shot_summary
from pipeline.results.tables import (
    algorithms_table,
    averages_markdown,
    budgets_table,
    checks_table,
    encoders_markdown,
    headline_table,
    mean_rates_table,
    paired_table,
    paper_tables,
    per_path_table,
    protocol_table,
    rate_cell,
    rates_table,
    summary_markdown,
    targets_markdown,
    zero_shot_table,
)

# The records each block is made from: `dvc exp show --json` documents and the runs' reports/eval folders.
SEEDS_FILE = "reports/seeds.json"  # the reference run (seed 0) and the other development seeds
SUMMARY_FILE = "reports/summary.json"  # `compare --seeds --summary` of the development seeds
ALGORITHMS_FILE = "reports/algorithms.json"  # the other algorithms on the development seeds
CONFIRMATION_FILE = "reports/confirmation.json"  # the confirmation run's seeds
CONFIRMATION_RUNS = "reports/confirmation/seed*/eval"  # each confirmation seed's reports/eval
PAPER_PROTOCOL_FILE = "reports/paper_protocol.json"
PAPER_PROTOCOL_FOLDER = "reports/paper_protocol/seed5/eval"
ALGORITHMS_CONFIRMATION_FILE = "reports/trials/algorithms_confirmation.json"  # PPO and DDPG, seeds 5-9
ALGORITHMS_CONFIRMATION_RUNS = "reports/trials/algorithms_confirmation.files.json:*/seed*/eval"  # <algo>/seed<N>
EXPERIMENTS_FILE = "reports/experiments.json"  # the earlier PPO and DDPG experiments
KANNADA_ENCODERS_FILE = "reports/trials/kannada_encoders.json"
KANNADA_BY_LANGUAGE_FILE = "reports/trials/kannada_encoders_by_language.json"
KANNADA_FILE = "reports/trials/kannada_zero_shot.json"
KANNADA_RUNS = "reports/trials/kannada_zero_shot.files.json:seed*/eval"  # each run's multi agent's reports/eval
TERRAIN_SEEDS = 2000  # maps the terrain table is measured over (env seeds 0-1999)
TERRAIN_EFFECT_FILE = "reports/terrain_effect.json"  # `guided-lander terrain-effect --save`
REWARD_CEILING_FILE = "reports/reward_ceiling.json"  # `guided-lander reward-ceiling --save`
FEW_SHOT_FILE = "reports/trials/few_shot_kn.json"  # `guided-lander few-shot kn --save`
CROSS_LANGUAGE_FILE = "reports/trials/cross_language_telugu.json"  # `guided-lander cross-language --save`
ADDED_LANGUAGE_PAGE = "docs/experiments/added-language.md"
REWARD_READING_PAGE = "docs/experiments/reward-reading.md"
REWARD_READING_RUNS = "reports/trials/reward_reading.files.json:"  # <reading>-s<seed>/, multi-<reading>-s0/
READINGS = ("strict", "paper")
SHIPPED_AGENTS = "models/shipped/{curriculum}/agent.json"  # the reference run's (seed 0) agents
REFERENCE_EVAL = "reports/eval"  # the reference run's (seed 0) evaluation
SAME_START_PAGE = "docs/experiments/same-start.md"
SAME_START_RECORD = "reports/trials/same_start.files.json:"  # reference_agents.md: the commands and their output
SAME_START_KINDS = {  # the command's rows -> the page's columns
    "first targets differ": "pairs, first targets differ: parted (median step)",
    "same first target, routes differ later": "same first target, routes differ later",
    "same route, other words": "same route, other languages",
}
ENCODER_MARGIN_PAGE = "docs/experiments/encoder-margin.md"
ENCODER_MARGIN_RUNS = "reports/trials/encoder_margin.files.json:"  # seed<N>_margin<M>.{embeddings,training}.json
ROUND2_PPO_PAGE = "docs/experiments/round2-ppo.md"
ROUND2_PPO_RUNS = "reports/trials/round2_ppo.files.json:seed*/eval"  # each seed's reports/eval, beside its agents/
# PPO's generated agent alone (the other curricula cut to one rollout, not evaluated), one folder an arm
ROUND2_GENERATED_RUNS = "reports/trials/round2_generated.files.json:{arm}/seed*/eval"
ROUND2_SAMPLING_PAGE = "docs/experiments/round2-sampling.md"
ROUND2_STEPS_PAGE = "docs/experiments/round2-ppo-steps.md"
BENCH_FILE = "reports/bench/{what}.json"  # `python -m pipeline bench <what> --save`
PERFORMANCE_PAGE = "docs/performance.md"

REFERENCE_PAGE = "docs/experiments/reference-run.md"
CONFIRMATION_PAGE = "docs/experiments/confirmation-run.md"
PAPER_PROTOCOL_PAGE = "docs/experiments/paper-protocol.md"
ALGORITHMS_CONFIRMATION_PAGE = "docs/experiments/algorithms-confirmation.md"
KANNADA_ENCODERS_PAGE = "docs/experiments/kannada-encoders.md"
KANNADA_PAGE = "docs/experiments/kannada-zero-shot.md"
# The suites whose one-seed paper-protocol rows the README quotes: new paths, away from the corners.
README_PROTOCOL_SUITES = ("unseen_telugu", "unseen_multi", "holdout_rest")


class Records:
    """What the blocks are made from, in the project folder ``root``, each file read once."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        self._read: dict[str, object] = {}

    def read(self, path: str):
        if path not in self._read:
            file = self.root / path
            try:
                self._read[path] = json.loads(file.read_text(encoding="utf-8"))
            except (OSError, json.JSONDecodeError) as error:
                raise CompareError(f"cannot read {file}: {error}") from None
        return self._read[path]

    @cached_property
    def params(self) -> Params:
        return load_params(self.root / PARAMS_FILE)

    def paper_curricula(self) -> dict[str, tuple[str, ...]]:
        """The curricula the paper trains (not the generated ones), with their languages."""
        return {name: langs for name, langs in self.params.curricula.items() if name not in self.params.generated}

    def run_folders(self, pattern: str) -> dict[str, Path]:
        """Label (the folder, as a user passes it to ``compare --per-path``) -> each run's folder that
        ``pattern`` names (:func:`pipeline.results.runs.run_folders`), by seed."""
        return run_folders(pattern, self.root)

    def bundle(self, pattern: str) -> Path:
        """The one folder ``pattern`` names, a bundle unpacked (``reports/trials/<trial>.files.json:``)."""
        (folder,) = self.run_folders(pattern).values()
        return folder

    @cached_property
    def confirmation(self) -> dict:
        return per_path_summary(self.run_folders(CONFIRMATION_RUNS))

    def algorithms_confirmation(self) -> dict[str, dict[int, Path]]:
        """Algorithm -> seed -> that run's reports/eval folder."""
        by_algo: dict[str, dict[int, Path]] = {}
        for folder in self.run_folders(ALGORITHMS_CONFIRMATION_RUNS).values():
            by_algo.setdefault(folder.parent.parent.name, {})[run_seed(folder)] = folder
        ordered = sorted(by_algo.items(), key=lambda item: ALGOS.index(item[0]))  # the registry's order
        return {algo: dict(sorted(runs.items())) for algo, runs in ordered}


def run_seed(eval_folder: Path) -> int:
    """The seed of a run kept as ``.../seed<N>/eval``."""
    return int(eval_folder.parent.name.removeprefix("seed"))


def seeds_label(seeds: Iterable[int]) -> str:
    """``seeds 5-9`` for a run of three or more consecutive seeds, else ``seeds 5, 6`` or ``seed 5``."""
    seeds = sorted(seeds)
    if len(seeds) > 2 and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"seeds {seeds[0]}-{seeds[-1]}"
    return f"seed{'s' * (len(seeds) > 1)} {', '.join(map(str, seeds))}"


# --- The blocks ------------------------------------------------------------------------------------


REFERENCE_COLUMNS = (
    "agent",
    "suite",
    "success",
    "faithful",
    "reward",
    "strict reward",
    "paper published (SAC)",
    *(name.replace("_", " ") for name in ABLATIONS),
    "text swapped: went to the region shown",
    "pilot success",
    "tour success",
    "tour faithful",
    "same start: pairs with other first targets parted",
    "episodes",
)


def reference_run_table(records: Records) -> str:
    """Seed 0's evaluation, every curriculum and suite, from its committed ``reports/eval`` files."""
    rows = ["| " + " | ".join(REFERENCE_COLUMNS) + " |", "|---|---|" + "---:|" * (len(REFERENCE_COLUMNS) - 2)]
    for curriculum in records.params.curricula:
        folder = f"reports/eval/{curriculum}"
        metrics = records.read(f"{folder}/metrics.json")
        ablated = {a: records.read(f"{folder}/ablations/{a}.json") for a in ABLATIONS}
        pilot, tour = records.read(f"{folder}/pilot.json"), records.read(f"{folder}/tour.json")
        same_start = records.read(f"{folder}/same_start.json")
        for name, m in metrics.items():
            parted = same_start[name]["first_target_differs_parted_rate"]
            cells = [
                curriculum,
                name,
                rate_cell(m, "success"),
                rate_cell(m, "faithful"),
                f"{m['reward']:.1f}",
                f"{m['reward_strict']:.1f}",
                "–" if m["paper_published"] is None else f"{m['paper_published']:g}",
                *(f"{ablated[a][name]['success_rate']:.0%}" for a in ABLATIONS),
                f"{ablated['text_swapped'][name]['went_to_shown_rate']:.0%}",
                f"{pilot[name]['success_rate']:.0%}",
                f"{tour[name]['success_rate']:.0%}",
                f"{tour[name]['faithful_rate']:.0%}",
                "–" if parted is None else f"{parted:.0%}",
                str(m["episodes"]),
            ]
            rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)


def confirmation_block(records: Records) -> str:
    summary = records.confirmation
    targets = confirmation_targets(records.params.curricula)
    return per_path_table(summary) + "\n\n" + targets_markdown(summary, targets)


def headline_block(records: Records) -> str:
    """The README's headline: the confirmation run over its seeds, with the targets."""
    seeds = records.run_folders(CONFIRMATION_RUNS)
    if len(seeds) < len(CONFIRMATION_SEEDS):
        raise CompareError(f"the headline waits for every confirmation seed; {CONFIRMATION_RUNS}: {len(seeds)}")
    summary = records.confirmation
    return headline_table(summary) + "\n\n" + targets_markdown(summary, confirmation_targets(records.params.curricula))


def paper_protocol_block(records: Records) -> str:
    """The paper protocol's one-seed rows beside the confirmation run's seed 5 and its five seeds."""
    beside = {
        "default, seed 5": records.root / "reports/confirmation/seed5/eval",
        "paper protocol, seed 5": records.root / PAPER_PROTOCOL_FOLDER,
    }
    label = f"default, {seeds_label(CONFIRMATION_SEEDS)}"
    return protocol_table(records.confirmation, label, beside, list(records.paper_curricula()))


def readme_paper_protocol_block(records: Records) -> str:
    """The README's part of :func:`paper_protocol_block`: its one-seed rows of new paths."""
    lines = paper_protocol_block(records).splitlines()
    quoted = [
        line
        for line in lines
        if not line.startswith("| ")
        or line.split(" | ")[0] == "| curriculum"
        or (line.split(" | ")[1] in README_PROTOCOL_SUITES and "seeds 5-9" not in line)
    ]
    return "\n".join(quoted)


def algorithms_confirmation_block(records: Records) -> str:
    """The other algorithms beside SAC over their confirmation seeds (the same frames, pairs and paths)."""
    sac_seeds = [run_seed(folder) for folder in records.run_folders(CONFIRMATION_RUNS).values()]
    everyone = f"SAC, {seeds_label(sac_seeds)}"
    summaries, algos = {everyone: records.confirmation}, {everyone: "sac"}
    for algo, runs in records.algorithms_confirmation().items():
        label = f"{algo.upper()}, {seeds_label(runs)}"
        summaries[label] = per_path_summary({f"seed{seed}": folder for seed, folder in runs.items()})
        algos[label] = algo
    return algorithms_table(summaries, algos, records.paper_curricula())


def _algo_settings(run: dict) -> dict:
    """The settings of the algorithm a ``dvc exp show`` run trained with, from its params."""
    params = run["data"]["params"]["params.yaml"]["data"]
    return {"algo": params["algo"], **params[params["algo"]]}


def algorithms_budget_block(records: Records) -> str:
    """What each algorithm of the comparison trained with, from the runs' params, and each other
    algorithm's difference from SAC paired by seed and path."""
    runs = [*records.read(CONFIRMATION_FILE), *records.read(ALGORITHMS_CONFIRMATION_FILE)]
    budgets: dict[str, tuple[str, ...]] = {}
    for run in runs:
        settings = _algo_settings(run)
        steps = " / ".join(f"{n:,}" for n in settings["steps"].values())
        cells = (steps, str(settings["n_envs"]), str(settings["net_arch"]), settings.get("backend", "sb3"))
        budgets.setdefault(settings["algo"], cells)
        if budgets[settings["algo"]] != cells:
            raise CompareError(f"the {settings['algo']} runs of the comparison trained with different settings")
    curricula = " / ".join(records.params.curricula)
    lines = [
        f"| algorithm | env steps ({curricula}) | envs | network | backend |",
        "|---|---:|---:|---|---|",
        *(
            f"| {algo.upper()} | " + " | ".join(cells) + " |"
            for algo, cells in sorted(budgets.items(), key=lambda a: ALGOS.index(a[0]))
        ),
        "",
        "The runs' records hold no wall time; the notes above give each run's minutes, on two CPUs.",
    ]
    sac = {run_seed(folder): folder for folder in records.run_folders(CONFIRMATION_RUNS).values()}
    for algo, by_seed in records.algorithms_confirmation().items():
        seeds = [seed for seed in by_seed if seed in sac]
        mine = {f"{algo.upper()} seed {seed}": by_seed[seed] for seed in seeds}
        theirs = {f"SAC seed {seed}": sac[seed] for seed in seeds}
        lines += [
            "",
            f"**{algo.upper()} against SAC**, {seeds_label(seeds)}:",
            "",
            paired_table(paired_summary(mine, theirs)),
        ]
    return "\n".join(lines)


def algorithm_paper_block(algo: str) -> Callable[[Records], str]:
    """The paper suites path by path for one other algorithm, over its confirmation seeds."""

    def make(records: Records) -> str:
        runs = records.algorithms_confirmation().get(algo, {})
        return paper_tables(per_path_summary({f"seed{seed}": folder for seed, folder in runs.items()}))

    return make


def kannada_zero_shot_block(records: Records) -> str:
    return zero_shot_table(zero_shot_summary(records.run_folders(KANNADA_RUNS), "kn"))


def terrain_block(seeds: int = TERRAIN_SEEDS) -> str:
    """The air each bottom region leaves over ``seeds`` maps, beside LunarLander's own terrain."""
    import gymnasium as gym

    from pipeline.lander.terrain import room_table

    guided, lunar = gym.make("GuidedLunarLander-v0"), gym.make("LunarLander-v3", continuous=True)
    return room_table(guided, range(seeds), lunar_env=lunar)


def terrain_effect_block(records: Records) -> str:
    """The paper's suites on both terrains, from the record of ``guided-lander terrain-effect --save``."""
    from pipeline.results.terrain_effect import terrain_effect_table

    record = records.read(TERRAIN_EFFECT_FILE)
    caption = (
        f"Machine: {record['machine']}; the agents of `{record['agents']}` and the scripted pilot, "
        f"{record['episodes']} flights a path from the evaluation's env seeds, the same on both terrains; success "
        "and faithful with their Wilson intervals over the flights, the paper reading's mean reward."
    )
    return caption + "\n\n" + terrain_effect_table(record["rows"])


def reward_ceiling_block(records: Records) -> str:
    """Each paper path's SAC number beside the reward's ceiling, from ``guided-lander reward-ceiling --save``."""
    from pipeline.results.reward_ceiling import reward_ceiling_table

    record = records.read(REWARD_CEILING_FILE)
    caption = (
        f"Machine: {record['machine']}; the scripted pilot with {record['gains']} gains, {record['episodes']} flights "
        "each a path from the evaluation's env seeds; pilot: its own gains' mean (and faithful share); best mean: "
        "the best gains' mean; a ceiling: the best faithful flight's reward."
    )
    return caption + "\n\n" + reward_ceiling_table(record["rows"])


def few_shot_block(records: Records) -> str:
    """The language added from each count of pairs, and the agents on routes written in it."""
    from pipeline.results.languages import few_shot_table

    record = records.read(FEW_SHOT_FILE)
    caption = (
        f"Machine: {record['machine']}; `guided-lander few-shot {record['language']}`: the agents of "
        f"`{record['agents']}`, {record['episodes']} flights a route of the unseen multi-language, mixed and "
        "holdout suites (59 routes), the same env seeds in both writings; faithful success summed over the suites, "
        "Wilson intervals over the flights (one seed's agents)."
    )
    return caption + "\n\n" + few_shot_table(record) + "\n\n" + few_shot_table(record, "success")


def cross_language_block(records: Records) -> str:
    """An agent on the same routes written in other languages, and the encoders' alignment."""
    from pipeline.results.languages import alignment_table, flights_table

    record = records.read(CROSS_LANGUAGE_FILE)
    caption = (
        f"Machine: {record['machine']}; `guided-lander cross-language`: the agents of `{record['agents']}` with the "
        f"encoders of `{record['encoders']}`, {record['episodes']} flights a route, the same env seeds in every "
        "writing; Wilson intervals over the flights (one seed's agent). Below, the mean cosine of a phrase to the "
        "same region's phrase in the other language, and to the nearest other region's."
    )
    return caption + "\n\n" + flights_table(record["flights"]) + "\n\n" + alignment_table(record["alignment"])


def bench_block(what: str) -> Callable[[Records], str]:
    """A saved run of ``python -m pipeline bench <what>``: its machine, commit and command, then its output."""

    def make(records: Records) -> str:
        record = records.read(BENCH_FILE.format(what=what))
        commit = record["commit"] or "unknown"
        return f"Run of commit `{commit}` on {record['machine']}: `{record['command']}`.\n\n{record['output'].strip()}"

    return make


def reward_reading_runs(records: Records, curriculum: str) -> dict[tuple[str, int], dict]:
    """(reading, seed) -> the agent's evaluation metrics, for the reward-reading trial's Telugu or
    multi agents (the trial's own evaluation, ``agent_metrics.json`` of each run's folder)."""
    root = records.bundle(REWARD_READING_RUNS)
    prefix = "" if curriculum == "telugu" else f"{curriculum}-"
    found = {}
    for reading in READINGS:
        for folder in sorted(root.glob(f"{prefix}{reading}-s*")):
            found[reading, int(folder.name.rsplit("-s", 1)[1])] = json.loads(
                (folder / "agent_metrics.json").read_text()
            )
    return found


REWARD_READING_SUITES = {
    "telugu": ("seen", "unseen_telugu", "holdout", "holdout_sides", "holdout_rest"),
    "multi": ("seen", "mixed", "unseen_multi", "holdout", "holdout_sides", "holdout_rest"),
}


def reward_reading_block(curriculum: str) -> Callable[[Records], str]:
    def make(records: Records) -> str:
        runs = reward_reading_runs(records, curriculum)
        suites = REWARD_READING_SUITES[curriculum]
        if curriculum == "telugu":
            return rates_table(("reading", "seed"), [((r, str(s)), m) for (r, s), m in runs.items()], suites)
        return rates_table(("reading",), [((r,), m) for (r, _), m in runs.items()], suites)

    return make


def reward_reading_means_block(records: Records) -> str:
    runs = reward_reading_runs(records, "telugu")
    columns = {reading: [m for (r, _), m in runs.items() if r == reading] for reading in READINGS}
    return mean_rates_table(columns, REWARD_READING_SUITES["telugu"])


def same_start_block(records: Records) -> str:
    """The same-start measurement's table, from what its three ``guided-lander same-start`` commands
    printed (the record keeps each command and its output)."""
    root = records.bundle(SAME_START_RECORD)
    text = (root / "reference_agents.md").read_text(encoding="utf-8")
    lines = [
        "| agent | suite | episodes per path | " + " | ".join(SAME_START_KINDS.values()) + " |",
        "|---|---|---:|---|---|---|",
    ]
    for run in text.split("$ guided-lander same-start ")[1:]:
        options = dict(re.findall(r"--(\w+) (\S+)", run.splitlines()[0]))
        found = {}
        for row in re.findall(r"^\| (.+?) \| (\d+) \| (.+?) \| (.+?) \|$", run, re.M):
            kind, pairs, parted, step = row
            found[kind] = f"{parted} of {pairs}" + ("" if step == "-" else f" ({step})")
        cells = [options["curriculum"], options["suite"], options["episodes"]]
        cells += [found.get(kind, "–") for kind in SAME_START_KINDS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def encoder_margin_block(records: Records) -> str:
    """The encoder-margin trial's test pairs per margin and seed, from each run's embedding report and
    training record."""
    root = records.bundle(ENCODER_MARGIN_RUNS)
    runs = []
    for file in root.glob("seed*_margin*.embeddings.json"):
        seed, margin = file.name.removesuffix(".embeddings.json").removeprefix("seed").split("_margin")
        runs.append((-float(margin), int(seed), margin, file))
    lines = [
        "| margin | seed | pair accuracy | pair ROC AUC | retrieval top-1, worst language | cross-language agreement "
        "| epochs (best) |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for _, seed, margin, file in sorted(runs):
        shown = json.loads(file.read_text(encoding="utf-8"))
        training = json.loads(
            file.with_name(file.name.replace(".embeddings.", ".training.")).read_text(encoding="utf-8")
        )
        cells = [margin, str(seed)]
        cells += [
            f"{shown[k]:.3f}"
            for k in ("pair_accuracy", "pair_roc_auc", "retrieval_top1_min", "cross_language_agreement")
        ]
        cells.append(f"{training['epochs_run']} ({training['best_epoch']})")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def reference_agents(records: Records) -> dict[str, dict]:
    return {c: records.read(SHIPPED_AGENTS.format(curriculum=c)) for c in records.params.curricula}


def development_budget_block(runs_pattern: str, label: str) -> Callable[[Records], str]:
    """A development trial's agents beside the reference run's: steps, envs, network, wall time."""

    def make(records: Records) -> str:
        runs = records.run_folders(runs_pattern).values()
        trial = {f"{label}, {folder.parent.name}": kept_agents(folder) for folder in runs}
        return budgets_table({**trial, "SAC, seed0 (the reference run)": reference_agents(records)})

    return make


def development_paired_block(runs_pattern: str) -> Callable[[Records], str]:
    """A development trial's seed 0 against the reference run (seed 0, today's defaults), paired by path."""

    def make(records: Records) -> str:
        runs = records.run_folders(runs_pattern)
        seed0 = {label: folder for label, folder in runs.items() if folder.parent.name == "seed0"}
        return paired_table(paired_summary(seed0, {REFERENCE_EVAL: records.root / REFERENCE_EVAL}))

    return make


def generated_arm(records: Records, arm: str) -> dict[str, Path]:
    """One arm of the generated-only development runs (``weight3``, ``steps1015808``), by seed. The arm
    ``weight1`` (PPO's defaults) starts with the seeds of round 2's PPO run, whose generated agents
    trained with the same code, params and encoders (the other curricula cut short change no generated
    agent)."""
    runs = records.run_folders(ROUND2_GENERATED_RUNS.format(arm=arm))
    if arm == "weight1":
        full = records.run_folders(ROUND2_PPO_RUNS)
        seeds = {run_seed(folder) for folder in full.values()}
        runs = {**full, **{label: f for label, f in runs.items() if run_seed(f) not in seeds}}
    return dict(sorted(runs.items(), key=lambda item: run_seed(item[1])))


def generated_arms_budget_block(arms: dict[str, str], reference: bool = False) -> Callable[[Records], str]:
    """The generated agents of each arm (arm -> label): steps, envs, network, wall time; with
    ``reference``, the reference run's generated agent (SAC, seed 0, today's defaults) below them."""

    def make(records: Records) -> str:
        agents = {
            f"{label}, {folder.parent.name}": {"generated": kept_agents(folder)["generated"]}
            for arm, label in arms.items()
            for folder in generated_arm(records, arm).values()
        }
        if reference:
            agents["SAC, seed0 (the reference run)"] = {"generated": reference_agents(records)["generated"]}
        return budgets_table(agents)

    return make


def generated_arm_paired_block(arm: str, against: str) -> Callable[[Records], str]:
    """One arm's generated agents against another's, paired by seed and path (the seeds both have)."""

    def make(records: Records) -> str:
        ours, theirs = generated_arm(records, arm), generated_arm(records, against)
        seeds = {run_seed(f) for f in ours.values()} & {run_seed(f) for f in theirs.values()}
        ours, theirs = ({label: f for label, f in side.items() if run_seed(f) in seeds} for side in (ours, theirs))
        return paired_table(paired_summary(ours, theirs, curricula=["generated"]))

    return make


@dataclass(frozen=True)
class Block:
    """One block: the page it is on, its marker's name, the function that makes it."""

    page: str
    name: str
    make: Callable[[Records], str]


BLOCKS: tuple[Block, ...] = (
    Block("README.md", "headline", headline_block),
    Block("README.md", "paper-protocol", readme_paper_protocol_block),
    Block(REFERENCE_PAGE, "reference-run", reference_run_table),
    Block(REFERENCE_PAGE, "summary", lambda r: summary_markdown(r.read(SUMMARY_FILE)).strip()),
    Block(CONFIRMATION_PAGE, "confirmation", confirmation_block),
    Block(CONFIRMATION_PAGE, "confirmation-checks", lambda r: checks_table(r.confirmation)),
    Block(CONFIRMATION_PAGE, "confirmation-paper", lambda r: paper_tables(r.confirmation)),
    Block(CONFIRMATION_PAGE, "confirmation-encoders", lambda r: encoders_markdown(r.read(CONFIRMATION_FILE))),
    Block(PAPER_PROTOCOL_PAGE, "paper-protocol", paper_protocol_block),
    Block(ALGORITHMS_CONFIRMATION_PAGE, "algorithms-confirmation", algorithms_confirmation_block),
    Block(ALGORITHMS_CONFIRMATION_PAGE, "algorithms-confirmation-paired", algorithms_budget_block),
    *(
        Block(ALGORITHMS_CONFIRMATION_PAGE, f"algorithms-confirmation-paper-{algo}", algorithm_paper_block(algo))
        for algo in ALGOS
        if algo != "sac"
    ),
    Block("docs/experiments/ppo-ddpg-earlier.md", "experiments", lambda r: averages_markdown(r.read(EXPERIMENTS_FILE))),
    Block(KANNADA_ENCODERS_PAGE, "kannada-encoders", lambda r: encoders_markdown(r.read(KANNADA_ENCODERS_FILE))),
    Block(
        KANNADA_ENCODERS_PAGE,
        "kannada-encoders-by-language",
        lambda r: encoders_markdown(r.read(KANNADA_BY_LANGUAGE_FILE)),
    ),
    Block(KANNADA_PAGE, "kannada-zero-shot", kannada_zero_shot_block),
    Block(KANNADA_PAGE, "kannada-zero-shot-encoders", lambda r: encoders_markdown(r.read(KANNADA_FILE))),
    Block("docs/design.md", "terrain", lambda r: terrain_block()),
    Block("docs/design.md", "terrain-effect", terrain_effect_block),
    Block("docs/design.md", "reward-ceiling", reward_ceiling_block),
    Block(PERFORMANCE_PAGE, "bench-env", bench_block("env")),
    Block(PERFORMANCE_PAGE, "bench-agents", bench_block("agents")),
    Block(ADDED_LANGUAGE_PAGE, "few-shot", few_shot_block),
    Block(ADDED_LANGUAGE_PAGE, "cross-language", cross_language_block),
    Block(REWARD_READING_PAGE, "reward-reading-telugu", reward_reading_block("telugu")),
    Block(REWARD_READING_PAGE, "reward-reading-telugu-means", reward_reading_means_block),
    Block(REWARD_READING_PAGE, "reward-reading-multi", reward_reading_block("multi")),
    Block(ENCODER_MARGIN_PAGE, "encoder-margin", encoder_margin_block),
    Block(SAME_START_PAGE, "same-start", same_start_block),
    Block(ROUND2_PPO_PAGE, "round2-ppo-budget", development_budget_block(ROUND2_PPO_RUNS, "PPO")),
    Block(ROUND2_PPO_PAGE, "round2-ppo", lambda r: per_path_table(per_path_summary(r.run_folders(ROUND2_PPO_RUNS)))),
    Block(ROUND2_PPO_PAGE, "round2-ppo-paired", development_paired_block(ROUND2_PPO_RUNS)),
    Block(
        ROUND2_SAMPLING_PAGE,
        "round2-sampling-budget",
        generated_arms_budget_block({"weight1": "PPO, weight 1", "weight3": "PPO, weight 3"}),
    ),
    Block(ROUND2_SAMPLING_PAGE, "round2-sampling-paired", generated_arm_paired_block("weight3", "weight1")),
    Block(
        ROUND2_SAMPLING_PAGE,
        "round2-sampling",
        lambda r: per_path_table(per_path_summary(generated_arm(r, "weight3"))),
    ),
    Block(
        ROUND2_STEPS_PAGE,
        "round2-ppo-steps-budget",
        generated_arms_budget_block(
            {"weight1": "PPO's defaults", "steps1015808": "PPO, twice its steps"}, reference=True
        ),
    ),
    Block(ROUND2_STEPS_PAGE, "round2-ppo-steps-paired", generated_arm_paired_block("steps1015808", "weight1")),
    Block(
        ROUND2_STEPS_PAGE,
        "round2-ppo-steps",
        lambda r: per_path_table(per_path_summary(generated_arm(r, "steps1015808"))),
    ),
)


def _pattern(name: str) -> re.Pattern:
    return re.compile(rf"(<!-- {re.escape(name)} -->\n)(.*?)(<!-- /{re.escape(name)} -->)", re.S)


def page_block(text: str, name: str) -> str | None:
    """The block ``name`` of a page's ``text``, stripped; None if the page has none."""
    match = _pattern(name).search(text)
    return None if match is None else match.group(2).strip()


def stale_blocks(root: Path, write: bool = False) -> list[str]:
    """``page: name`` of each block of :data:`BLOCKS` that differs from what its function makes from
    the records in ``root`` (or that its page lacks); with ``write``, each one that differs written."""
    records, stale = Records(root), []
    pages: dict[str, str] = {}
    for block in BLOCKS:
        file = Path(root) / block.page
        text = pages.setdefault(block.page, file.read_text(encoding="utf-8"))
        made = block.make(records).strip()
        committed = page_block(text, block.name)
        if committed == made:
            continue
        stale.append(f"{block.page}: {block.name}" + (" (no such block)" if committed is None else ""))
        if write and committed is not None:
            pages[block.page] = _pattern(block.name).sub(
                lambda m, made=made: m.group(1) + made + "\n" + m.group(3), text
            )
            file.write_text(pages[block.page], encoding="utf-8")
    return stale
