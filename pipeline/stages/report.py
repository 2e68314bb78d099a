"""Stage ``report``: the results page ``reports/README.md`` and its pictures in ``reports/figures/``.

Reads the evaluations (``evaluate``), the training curves (``train_agent``) and the embedding
metrics (``embedding_report``) of every curriculum and writes: the paper's headline averages and
Tables 3, 4 and 5 with this run's reward and success beside the paper's; where the paper's reward
goes (steps off the path and the other costs, paths with a diagonal leg apart); the training curves; per
suite, the 3x3 grid with every flown trajectory, and a GIF of one flight (re-flown from its seed:
the agent is deterministic) with the instruction in its own scripts.
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib.pyplot as plt  # headless: falls back to the Agg backend
import pandas as pd
from matplotlib.patches import Rectangle

from pipeline.config.params import Params, load_params
from pipeline.core import outputs
from pipeline.embedding.datasets import read_table
from pipeline.evaluation.evaluate import (
    AGENT,
    BASELINES,
    EPISODES_SCHEMA,
    HOLDOUT_PARTS,
    SLIP_STEPS,
    diagonal_legs,
    suite_metrics,
    with_holdout_parts,
)
from pipeline.evaluation.flight import flight_images, fly, write_gif
from pipeline.evaluation.layout import EPISODES_FILE, SAME_START_FILE, metrics_file
from pipeline.evaluation.parting import PART_DISTANCE, summary_table
from pipeline.evaluation.plan import evaluation_suites
from pipeline.evaluation.policies import ABLATIONS
from pipeline.grid.regions import PAD_X, PAD_Y, REGIONS, WORLD_H, WORLD_W, region_bounds, region_center
from pipeline.lander.reward import LEG_ON_PAD_REWARD
from pipeline.language.lexicon import parse_instruction
from pipeline.language.suites import through_bottom_sides
from pipeline.results.plots import save_figure
from pipeline.stages import run_stage
from pipeline.training.agents import load_agent

CURVES = ("success_rate", "mean_reward", "completion", "mean_length")
PAD_HALF_WIDTH = 2.0  # LunarLander's helipad: 2 of its 10 terrain chunks of 2 world units
CURVE_TABLE_ROWS = 12  # rows of the training-curve table on the page (the TSVs have them all)


def pilot_warmup_note(records: dict[str, dict]) -> str:
    """What the agents' records say of the pilot warm-up (``training.pilot_steps``; the curricula
    share the training params), if they used it."""
    warmup = next((r["pilot_warmup"] for r in records.values() if r.get("pilot_warmup")), None)
    if warmup is None:
        return ""
    return f", the scripted pilot flying the first {warmup['steps']:,} env steps (noise {warmup['noise']:g})"


def away_start_note(records: dict[str, dict]) -> str:
    """Which curricula started training episodes away from their path (``curricula.<c>.away_start``)."""
    shares = [f"{c} {r['away_start']:.0%}" for c, r in records.items() if r.get("away_start")]
    return f", training episodes started away from the path: {', '.join(shares)}" if shares else ""


def read_json(file: Path, made_by: str) -> dict:
    if not file.exists():
        raise FileNotFoundError(
            f"{file} does not exist; it is made by the '{made_by}' stage: run `dvc repro {made_by}`"
        )
    return json.loads(file.read_text(encoding="utf-8"))


def training_curves(curriculum: str) -> pd.DataFrame:
    """The training-time evaluations of a curriculum: step and each curve of :data:`CURVES`."""
    folder = outputs.TRAINING_REPORT / curriculum / "plots" / "metrics" / "eval"
    curves = None
    for name in CURVES:
        file = folder / f"{name}.tsv"
        if not file.exists():
            return pd.DataFrame(columns=["step", *CURVES])  # too short a run to evaluate during training
        column = pd.read_csv(file, sep="\t")[["step", name]]
        curves = column if curves is None else curves.merge(column, on="step")
    return curves


def plot_training(curves: dict[str, pd.DataFrame], file: Path) -> None:
    figure, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    for curriculum, frame in curves.items():
        axes[0].plot(frame.step, frame.success_rate, marker=".", label=curriculum)
        axes[1].plot(frame.step, frame.mean_reward, marker=".", label=curriculum)
    axes[0].set(xlabel="env steps", ylabel="success rate", ylim=(-0.03, 1.03), title="evaluation success")
    axes[1].set(xlabel="env steps", ylabel="paper reward", title="evaluation reward")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend()
    save_figure(figure, file, dpi=90)


PANEL_COLUMNS = 10  # small multiples: at most this many paths a row


def plot_trajectories(episodes: pd.DataFrame, entries: list, title: str, file: Path) -> None:
    """Small multiples, one panel per path: the 3x3 grid, the path's waypoints joined in order
    (grey), and every episode's trajectory: green a faithful success, orange a success off the
    path, red dotted a failure."""
    numbers = sorted(episodes.path_number.unique())
    columns = min(PANEL_COLUMNS, len(numbers))
    rows = -(-len(numbers) // columns)
    figure, axes = plt.subplots(rows, columns, figsize=(1.75 * columns, 1.35 * rows + 0.5), squeeze=False)
    for ax in axes.flat[len(numbers) :]:
        ax.axis("off")
    for ax, number in zip(axes.flat, numbers, strict=False):
        for region in REGIONS:
            x0, x1, y0, y1 = region_bounds(region)
            ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, color="0.8", lw=0.5))
        ax.plot([PAD_X - PAD_HALF_WIDTH, PAD_X + PAD_HALF_WIDTH], [PAD_Y, PAD_Y], color="goldenrod", lw=2)
        route = [region_center(r) for r in entries[number - 1].path.regions]
        ax.plot(*zip(*route, strict=True), color="0.55", lw=1.2, ls="--", marker=".", ms=4, zorder=1)
        for row in episodes[episodes.path_number == number].itertuples():
            colour = "tab:green" if row.faithful else ("tab:orange" if row.success else "tab:red")
            ax.plot(row.trajectory_x, row.trajectory_y, color=colour, alpha=0.6, lw=0.7, ls="-" if row.success else ":")
        ax.set(xlim=(0, WORLD_W), ylim=(0, WORLD_H + 0.5), aspect="equal", xticks=[], yticks=[])
        ax.set_title(f"path {number}", fontsize=7, pad=2)
    handles = [
        plt.Line2D([], [], color="tab:green", label="faithful success"),
        plt.Line2D([], [], color="tab:orange", label="success, off the path"),
        plt.Line2D([], [], color="tab:red", ls=":", label="failed"),
        plt.Line2D([], [], color="0.55", ls="--", marker=".", label="the path's waypoints"),
    ]
    figure.suptitle(title, fontsize=9)
    figure.legend(handles=handles, loc="lower center", ncol=4, fontsize=7, frameon=False)
    save_figure(figure, file, dpi=70, rect=(0, 0.06, 1, 1))


SIDE_CONDITIONS = (*ABLATIONS, *BASELINES)  # the columns beside the agent's numbers: their success
CONDITION_COLUMNS = " | ".join(f"{c.replace('_', ' ')} success" for c in SIDE_CONDITIONS)


def percent(value: float) -> str:
    return f"{value:.0%}"


def rate(summary: dict, name: str) -> str:
    """A rate of a summary with its 95% interval: ``"90% [82, 95]"``."""
    low, high = summary[f"{name}_ci95"]
    return f"{summary[f'{name}_rate']:.0%} [{low:.0%}, {high:.0%}]"


def suite_table(rows: pd.DataFrame, entries: list) -> str:
    """Markdown: one row per path, this run beside the paper (where it gives a number)."""
    lines = [
        "| # | path | paper published | reward (mean ± std) | strict reward | faithful | success | completion "
        f"| landing | steps | {CONDITION_COLUMNS} |",
        "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|" + "---:|" * len(SIDE_CONDITIONS),
    ]
    for row in rows.itertuples():
        paper = "–" if pd.isna(row.paper_published) else f"{row.paper_published:g}"
        lines.append(
            f"| {row.path_number} | {entries[row.path_number - 1].path.instruction} | {paper} | "
            f"{row.reward:.1f} ± {row.reward_std:.1f} | {row.reward_strict:.1f} | {percent(row.faithful_rate)} | "
            f"{percent(row.success_rate)} | "
            f"{percent(row.completion)} | {percent(row.landing_rate)} | {row.mean_length:.0f} | "
            + " | ".join(percent(getattr(row, f"{c}_success_rate")) for c in SIDE_CONDITIONS)
            + " |"
        )
    return "\n".join(lines)


LANDING_PAY = 2 * LEG_ON_PAD_REWARD  # a landing that holds, both legs on the pad
REWARD_COSTS_HEADER = [
    "| agent | suite | paths | successes | strict reward | steps | off the path | other costs |",
    "|---|---|---|---:|---:|---:|---:|---:|",
]


def reward_costs(curriculum: str, agent_episodes: pd.DataFrame) -> list[str]:
    """Rows of the table of where the strict reading's reward goes: per suite, the successful episodes on
    the paths without a diagonal leg and on those with one, each with its mean strict reward, steps,
    steps off the path (each costs 1) and the rest of the cost below the landing's pay (steps
    without progress, tilt, an early touchdown)."""
    successes = agent_episodes[agent_episodes.success]
    diagonal_paths = [path for path in successes.path.unique() if diagonal_legs(parse_instruction(path).regions)]
    diagonal = successes.path.isin(diagonal_paths)
    rows = []
    for suite in agent_episodes.suite.unique():
        for with_diagonal, label in ((False, "no diagonal leg"), (True, "a diagonal leg")):
            chosen = successes[(successes.suite == suite) & (diagonal == with_diagonal)]
            if chosen.empty:
                continue
            other = LANDING_PAY - chosen.reward_strict - chosen.off_path_steps
            rows.append(
                f"| {curriculum} | {suite} | {label} ({chosen.path.nunique()}) | {len(chosen)} | "
                f"{chosen.reward_strict.mean():.1f} | {chosen.steps.mean():.0f} | {chosen.off_path_steps.mean():.1f} | "
                f"{other.mean():.1f} |"
            )
    return rows


def headline_row(curriculum: str, label: str, paths: int, paper: str, summaries: dict, name: str = "") -> str:
    """One row of the headline table: the agent on suite ``name`` (default: ``label``), the
    ablations', the pilot's and the text-blind tour's success beside it."""
    name = name or label
    m = summaries[AGENT][name]
    beside = " | ".join(percent(summaries[c][name]["success_rate"]) for c in SIDE_CONDITIONS)
    return (
        f"| {curriculum} | {label} | {paths} | {m['episodes']} | {paper} "
        f"| {m['reward']:.1f} ± {m['reward_std']:.1f} | {m['reward_strict']:.1f} | {rate(m, 'faithful')} "
        f"| {rate(m, 'success')} | {percent(m['off_path_share'])} | {beside} |"
    )


def gif_flight(episodes: pd.DataFrame) -> pd.Series:
    """The episode a suite's GIF shows: its first success, or its first episode."""
    successes = episodes[episodes.success]
    return (successes if len(successes) else episodes).sort_values(["path_number", "episode"]).iloc[0]


def curriculum_section(params: Params, curriculum: str, figures: Path) -> tuple[list[str], list[str], list[str]]:
    """(headline table rows, reward cost rows, page section) of one curriculum; draws its figures."""
    course = params.curriculum(curriculum)
    languages = course.languages
    made_by = f"evaluate@{curriculum}"
    summaries = {c: read_json(metrics_file(curriculum, c), made_by) for c in (AGENT, *SIDE_CONDITIONS)}
    same_start = read_json(outputs.EVAL_REPORT / curriculum / SAME_START_FILE, made_by)
    rows = pd.read_csv(outputs.EVAL_REPORT / curriculum / "paths.csv")
    table = read_table(outputs.EVAL_EPISODES / curriculum / EPISODES_FILE, EPISODES_SCHEMA, made_by)
    episodes = table.to_pandas()
    # The holdout's two parts for every condition, from the episodes (the metrics files have the agent's).
    flat = with_holdout_parts(episodes.drop(columns=["trajectory_x", "trajectory_y"]))
    for condition, group in flat[flat.suite.isin(HOLDOUT_PARTS)].groupby("condition", sort=False):
        summaries[condition].update(suite_metrics(group))
    agent_episodes = episodes[episodes.condition == AGENT]
    model, record, guidance = load_agent(outputs.AGENTS / curriculum, outputs.ENCODERS)

    headline, section = [], [f"## The {curriculum} agent ({', '.join(languages)})", ""]
    for name, suite in evaluation_suites(languages, course.suites, params.evaluate).items():
        entries = suite.entries
        m = summaries[AGENT][name]
        paper = "–" if m["paper_published"] is None else f"{m['paper_published']:g}"
        headline.append(headline_row(curriculum, name, len(entries), paper, summaries))
        if suite.generated:
            for part, through in HOLDOUT_PARTS.items():
                if part in m:
                    count = sum(through_bottom_sides(entry.path.regions) == through for entry in entries)
                    label = "↳ through bottom left or right" if through else "↳ elsewhere"
                    headline.append(headline_row(curriculum, label, count, paper, summaries, part))
        suite_episodes = agent_episodes[agent_episodes.suite == name]
        stem = f"{curriculum}_{name}"
        plot_trajectories(suite_episodes, entries, f"{curriculum} agent: {suite.title}", figures / f"{stem}.png")
        chosen = gif_flight(suite_episodes)
        path = entries[int(chosen.path_number) - 1].path
        flight = fly(model, guidance, path, seed=int(chosen.seed), record_frames=True)
        outcome = "success" if flight.result.success else "failed"
        caption = f"{name} path {chosen.path_number}, seed {chosen.seed}: {outcome}"
        write_gif(flight_images(flight, path, caption), figures / f"{stem}.gif")
        ablation_lines = [
            f"| {condition.replace('_', ' ')} | {rate(summaries[condition][name], 'faithful')} "
            f"| {rate(summaries[condition][name], 'success')} | {summaries[condition][name]['reward']:.1f} "
            f"| {summaries[condition][name]['episodes']} |"
            for condition in (AGENT, *SIDE_CONDITIONS)
        ]
        swapped = summaries["text_swapped"][name]
        section += [
            f"### {suite.title}",
            "",
            f"{m['episodes']} agent episodes ({m['episodes'] // len(entries)} per path). Paper's average reward for "
            f"{record['algo'].upper()}: {paper}; this run: {m['reward']:.1f} (strict reading "
            f"{m['reward_strict']:.1f}), faithful {rate(m, 'faithful')}, "
            f"success {rate(m, 'success')}.",
            "",
            "| flown by | faithful | success | reward | episodes |",
            "|---|---:|---:|---:|---:|",
            *ablation_lines,
            "",
            f"With the text swapped, the lander entered the region shown before the one instructed in "
            f"{rate(swapped, 'went_to_shown')} of the episodes.",
            "",
            f"The same start, other instructions: the agent flew every path of the suite {suite.ablation_episodes} "
            "times from the same env seeds; the flights are paired by episode, and a pair *parted* once the two "
            f"landers were more than {PART_DISTANCE:g} world unit apart.",
            "",
            summary_table(same_start[name]),
            "",
            suite_table(rows[rows.suite == name], entries),
            "",
            f"![trajectories](figures/{stem}.png) ![flight](figures/{stem}.gif)",
            "",
            f"Every episode's trajectory, one panel per path (green: faithful success, orange: success off the "
            f"path, red dotted: failed; grey: the path). The GIF re-flies path {chosen.path_number} "
            f"with seed {chosen.seed} ({outcome}, {flight.result.steps} steps, reward {flight.result.reward:.1f}).",
            "",
        ]
    return headline, reward_costs(curriculum, agent_episodes), section


def main() -> None:
    params = load_params()
    with outputs.replacing(outputs.REPORT, outputs.FIGURES) as (page_file, figures):
        count = write_report(params, page_file, figures)
    print(f"report: wrote {outputs.REPORT} and {count} figures")


def write_report(params, page_file, figures) -> int:
    """The results page as ``page_file`` and its pictures in folder ``figures``; how many pictures."""
    embeddings = read_json(outputs.EMBEDDINGS_REPORT / "metrics.json", "embedding_report")

    headline = [
        "| agent | suite | paths | episodes | paper published | reward (mean ± std) | strict reward | faithful "
        f"| success | off path | {CONDITION_COLUMNS} |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|" + "---:|" * len(SIDE_CONDITIONS),
    ]
    costs = list(REWARD_COSTS_HEADER)
    sections, curves, records = [], {}, {}
    for curriculum in params.curricula:
        rows, cost_rows, section = curriculum_section(params, curriculum, figures)
        headline += rows
        costs += cost_rows
        sections += section
        curves[curriculum] = training_curves(curriculum)
        records[curriculum] = read_json(outputs.AGENTS / curriculum / "agent.json", "train_agent")
    plot_training(curves, figures / "training.png")

    curve_lines = [
        "| curriculum | env steps | success | reward | completion | length |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for curriculum, frame in curves.items():
        shown = frame.iloc[:: max(1, -(-len(frame) // CURVE_TABLE_ROWS))] if len(frame) else frame
        if len(frame) and shown.index[-1] != frame.index[-1]:
            shown = pd.concat([shown, frame.iloc[[-1]]])
        for row in shown.itertuples():
            curve_lines.append(
                f"| {curriculum} | {row.step:,} | {percent(row.success_rate)} | {row.mean_reward:.1f} | "
                f"{percent(row.completion)} | {row.mean_length:.0f} |"
            )
    trained = [
        f"| {c} | {r['algo']} | {r['steps']:,} | {r['wall_time_s']:.0f} s | {r['env_steps_per_s']} | "
        f"{r['final_evaluation']['eval/success_rate']:.0%} |"
        for c, r in records.items()
    ]
    machine = next(iter(records.values()))["machine"]
    retrieval = ", ".join(f"{k} {v:.3f}" for k, v in embeddings["retrieval_top1"].items())
    page = "\n".join(
        [
            "# Results",
            "",
            f"Written by the `report` stage of `dvc repro` (params.yaml: algo `{params.algo}`, seed {params.seed}, "
            f"training reward shaping {params.training.shaping:g} (progress) and "
            f"{params.training.landing_shaping:g} (landing)"
            + (f", {params.training.touchdown_shaping:g} (touchdown)" if params.training.touchdown_shaping else "")
            + pilot_warmup_note(records)
            + away_start_note(records)
            + f", {params.evaluate.episodes} evaluation episodes "
            f"per path). Machine: {machine}. Every number below comes from this run's files in `reports/`.",
            "",
            "Rewards are the paper's reward (`pipeline/lander/reward.py`), whatever the agent was trained on, in two "
            "readings of the same flights: *reward* is the paper reading (-1 for a step that moves away from the "
            "target or leaves the leg's regions, a diagonal leg's corner regions included; 0 otherwise, at rest "
            "too), *strict reward* charges every step that does not close on the target or is outside the last "
            "waypoint's and the target's regions; *paper published* is the paper's own number. Success is every "
            "waypoint reached in order and a landing that held; faithful success "
            f"is a success that never strays more than {SLIP_STEPS} steps into a region off its path (a diagonal "
            "leg's corner cut allowed; `pipeline/evaluation/evaluate.py`). Rates carry 95% Wilson intervals over the "
            "episodes. The pilot is the scripted oracle; the *tour* is the pilot flying one fixed tour whatever the "
            "instruction (text-blind: what success is worth without reading). The ablations are the same agent "
            "with its target text embedding set to 0 (*text zeroed*), another region's (*text shuffled*), the "
            "mean of its training targets' (*text mean*), or that of another region its training instructs "
            "(*text swapped*), or its frame embedding set to 0 (*frame zeroed*); all fly the same episodes "
            "(same paths and seeds). `holdout`: "
            f"{params.evaluate.holdout.paths} generated paths (seed {params.evaluate.holdout.seed}), none of them "
            "a path of the paper, through all nine regions; its rows *through bottom left or right* and "
            "*elsewhere* split it by whether a path visits those two regions.",
            "",
            "## Headline: the paper's averages beside this run's",
            "",
            *headline,
            "",
            "## Where the strict reading's reward goes",
            "",
            f"A landing that holds pays {LANDING_PAY:g}; every step without progress towards the target, or "
            "in a region off the path, costs 1 (tilt beyond 45 degrees costs more). Over the agent's successful "
            "episodes, per suite, the paths without a diagonal leg (one that changes row and column, such as "
            "middle left -> bottom center) and those with one (paths in brackets): mean strict reward, steps, "
            f"steps off the path, and the other costs ({LANDING_PAY:g} - reward - off-path steps: "
            "steps without progress, tilt, early touchdowns). A diagonal leg's straight line crosses from one "
            "region to the next only at their shared corner; a flight that cuts it wider passes through one of "
            "the two corner regions, off the path under the strict reading (the paper reading and faithful "
            "success allow it).",
            "",
            *costs,
            "",
            *sections,
            "## Training",
            "",
            "| curriculum | algo | env steps | wall time | env steps/s | final success (training paths) |",
            "|---|---|---:|---:|---:|---:|",
            *trained,
            "",
            "![training curves](figures/training.png)",
            "",
            "Evaluations during training (deterministic episodes on the training paths; every row is in "
            "`reports/training/<curriculum>/plots/metrics/eval/*.tsv`):",
            "",
            *curve_lines,
            "",
            "## Encoders",
            "",
            f"Test-split pair accuracy {embeddings['pair_accuracy']:.3f}, ROC-AUC {embeddings['pair_roc_auc']:.3f}, "
            f"image-to-text retrieval top-1 {retrieval}, cross-language agreement "
            f"{embeddings['cross_language_agreement']:.3f}. "
            "The full report: [embeddings/README.md](embeddings/README.md).",
            "",
        ]
    )
    page_file.write_text(page, encoding="utf-8")
    return len(list(figures.iterdir()))


if __name__ == "__main__":
    run_stage(main)
