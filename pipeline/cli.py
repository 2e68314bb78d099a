"""Command line of the project: fly an instruction, compare algorithms, benchmarks, the pilot check."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from pathlib import Path

from pipeline.language.lexicon import InstructionError, default_lexicon


def _bench(args: argparse.Namespace) -> int:
    from pipeline.core.machine import machine_description
    from pipeline.results.bench import bench_agents, bench_encoders, bench_env, bench_evaluate, code_version

    if args.what == "env":
        text = bench_env(steps=args.steps, rounds=args.rounds, seed=args.seed)
    elif args.what == "encoders":
        text = bench_encoders(seed=args.seed)
    elif args.what == "evaluate":
        text = bench_evaluate(rounds=args.rounds)
    else:
        text = bench_agents(steps=args.steps, rounds=args.rounds)
    print(text)
    if args.save:
        command = f"python -m pipeline bench {args.what} --steps {args.steps} --rounds {args.rounds} --seed {args.seed}"
        record = {"machine": machine_description(), "commit": code_version(), "command": command, "output": text}
        _write_json(args.save, record, indent=1)
    return 0


def _pilot(args: argparse.Namespace) -> int:
    from pipeline.evaluation.evaluate import route_length_table
    from pipeline.lander.pilot import pilot_success_table

    if args.terrain:
        from pipeline.results.blocks import terrain_block

        print(
            f"Over {args.seeds} maps (env seeds 0-{args.seeds - 1}). Free height: the region's top edge less the "
            "terrain under it (a landed lander's center is 0.6 above the ground).\n"
        )
        print(terrain_block(args.seeds))
    elif args.lengths:
        print(route_length_table(routes=args.seeds, first_seed=args.first_seed))
    else:
        print(pilot_success_table(seeds=args.seeds, noise=args.noise, first_seed=args.first_seed))
    return 0


ZERO_SHOT = Path("models/zero_shot")
"""Reference agents for a language no curriculum trains on: ``<language>/`` is laid out as
``models/shipped`` (``python -m pipeline ship`` in a reference experiment whose encoders learned the
language, docs/pipeline.md), and flies an instruction in it that the agent chosen cannot read."""
FLY_CURRICULUM = "generated"  # the agent that follows new instructions


def _zero_shot_curricula(root: Path = Path(".")) -> dict[str, list[Path]]:
    """Curriculum -> the zero-shot reference folders (``models/zero_shot/<language>``) that ship it."""
    from pipeline.training.shipped import MANIFEST

    found: dict[str, list[Path]] = {}
    for folder in sorted((root / ZERO_SHOT).glob(f"*/{MANIFEST}")):
        for curriculum in json.loads(folder.read_text(encoding="utf-8"))["agents"]:
            found.setdefault(curriculum, []).append(folder.parent)
    return found


def _unread_languages(vocabulary, path) -> list[str]:
    """The languages of ``path``'s phrases with letters ``vocabulary`` (the encoders') never saw."""
    return list(dict.fromkeys(w.language for w in path.waypoints if not vocabulary.covers(w.text)))


def _unread_by(encoder_dir: Path, path) -> list[str]:
    """:func:`_unread_languages` of the encoders in ``encoder_dir``, less the languages added to them
    (``add-language``); none when they cannot be read: loading them says what is wrong."""
    from pipeline.core.errors import PipelineError
    from pipeline.embedding.encoders import VOCABULARY_FILE, CharVocabulary
    from pipeline.embedding.languages import added_languages

    try:
        vocabulary = CharVocabulary(json.loads((encoder_dir / VOCABULARY_FILE).read_text(encoding="utf-8")))
        added = added_languages(encoder_dir)
    except (OSError, ValueError, PipelineError):
        return []
    return [language for language in _unread_languages(vocabulary, path) if language not in added]


def _added_language_encoders(encoder_dir: Path, path) -> Path | None:
    """An encoders folder of ``add-language`` (``models/languages/*``) made from the encoders in
    ``encoder_dir`` that reads every language of ``path``, or None."""
    from pipeline.add_language import LANGUAGES_HOME
    from pipeline.embedding.encoders import checksum

    try:
        base = checksum(encoder_dir)
    except OSError:
        return None
    for folder in sorted(p for p in LANGUAGES_HOME.glob("*") if p.is_dir()):
        try:
            same = checksum(folder) == base
        except OSError:
            continue
        if same and not _unread_by(folder, path):
            return folder
    return None


def _agent_source(curriculum: str, path, chosen: bool, shipping: dict[str, list[Path]]):
    """Where the agent that flies ``path`` is read from: ``curriculum``'s (your own run's, else the
    shipped one) unless its encoders cannot read ``path``; then a zero-shot reference agent of that
    curriculum whose encoders can, or, when the user chose no curriculum, of any curriculum
    (``shipping``: :func:`_zero_shot_curricula`). Returns ``(source, curriculum)``; ``source`` is
    None when there is no agent at all."""
    from pipeline.training.shipped import ENCODERS, AgentSource, agent_source

    source = agent_source(curriculum)
    unread = _unread_by(source.encoder_dir, path) if source is not None and path is not None else []
    if not unread and (source is not None or path is None):
        return source, curriculum
    added = _added_language_encoders(source.encoder_dir, path) if unread else None
    if added is not None:
        names = default_lexicon().language_names
        print(f"{', '.join(names[c] for c in unread)}: read through the encoders {added} (added by add-language)")
        return dataclasses.replace(source, encoder_dir=added), curriculum
    for candidate in [curriculum] + ([] if chosen else sorted(set(shipping) - {curriculum})):
        for folder in shipping.get(candidate, []):
            reference = AgentSource(folder / candidate, folder / ENCODERS, shipped=True)
            if (reference.agent_dir / "model.zip").is_file() and not _unread_by(reference.encoder_dir, path):
                if unread:
                    names = default_lexicon().language_names
                    print(
                        f"the {curriculum} agent's encoders never learned {', '.join(names[c] for c in unread)}: "
                        f"the {candidate} agent of the zero-shot reference {folder} flies it"
                    )
                return reference, candidate
    return source, curriculum


def _load_agent(curriculum: str | None, path=None):
    """The trained agent of ``curriculum`` (None: the one ``fly`` flies by default) as ``(model,
    record, guidance, curriculum)``, its source printed; for an instruction ``path`` its encoders
    cannot read, a zero-shot reference agent that can (``ZERO_SHOT``); or, for an unknown curriculum
    or a missing or damaged agent, the exit status of the error printed."""
    from pipeline.config.params import ParamsError, load_params
    from pipeline.training.shipped import shipped_curricula

    chosen = curriculum is not None
    curriculum = curriculum or FLY_CURRICULUM
    try:
        shipping = _zero_shot_curricula()
        curricula = sorted(set(load_params().curricula) | set(shipped_curricula()) | set(shipping))
    except ParamsError as error:
        return _error(error)
    except (OSError, ValueError, KeyError) as error:  # a damaged manifest: a set-up error
        return _error(f"cannot read the shipped agents' manifests ({error}); `git checkout models` restores them")
    if curriculum not in curricula:  # a name, never a path
        return _error(
            ValueError(
                f"unknown curriculum {curriculum!r}; curricula (params.yaml, shipped agents): {', '.join(curricula)}"
            )
        )
    source, curriculum = _agent_source(curriculum, path, chosen, shipping)
    if source is None:
        return _error(
            f"no {curriculum} agent: neither your own run's (models/agents/{curriculum}) nor a shipped "
            f"one; `dvc repro train_agent` makes it"
        )
    from pipeline.training.agents import load_agent

    try:
        model, record, guidance = load_agent(source.agent_dir, source.encoder_dir)
    except Exception as error:  # mismatched or damaged files: a set-up error, not a failed flight
        return _error(f"cannot load {source.describe()}: {error}; `dvc repro train_agent` makes it anew")
    print(f"using {source.describe()}")
    return model, record, guidance, curriculum


def _gif_file(text: str) -> Path:
    """``--gif``'s argument as an absolute path; one that ends in a separator names a folder."""
    if text.endswith(("/", os.sep)):
        raise argparse.ArgumentTypeError(f"{text!r} names a folder; name a file in it, e.g. {text}flight.gif")
    return Path(text).absolute()


def _gif_problem(gif: Path) -> str | None:
    """Why the GIF cannot be written at ``gif`` (checked before flying), or None."""
    from pipeline.language.lexicon import quoted

    if gif.is_dir():
        return f"{quoted(str(gif))} is a folder; name a file in it, e.g. {gif / 'flight.gif'}"
    if gif.suffix.lower() != ".gif":
        return f"the GIF's file name must end in .gif, not {quoted(gif.name)}"
    if gif.exists() and not os.access(gif, os.W_OK):
        return f"{quoted(str(gif))} exists and is not writable"
    folder = gif.parent
    if not folder.is_dir() or not os.access(folder, os.W_OK):
        return f"{quoted(str(folder))} is not a writable folder"
    return None


def _fly(args: argparse.Namespace) -> int:
    path = default_lexicon().parse(args.instruction)  # a bad instruction fails before any loading
    if args.gif is not None:
        problem = _gif_problem(args.gif)
        if problem is not None:
            return _error(f"cannot write the GIF: {problem}")
    loaded = _load_agent(args.curriculum, path)
    if isinstance(loaded, int):
        return loaded
    model, record, guidance, curriculum = loaded
    from pipeline.evaluation.flight import flight_images, fly, untrained_parts, write_gif
    from pipeline.training.shipped import ENCODERS

    lexicon = default_lexicon()
    names = lexicon.language_names
    # The encoders read a language only if they learned it: its letters stand for nothing to them otherwise.
    unlearned = list(dict.fromkeys(w.language for w in path.waypoints if not guidance.reads(w.text, w.language)))
    if unlearned:
        readers = [
            c
            for c, folders in _zero_shot_curricula().items()
            if c != curriculum and any(not _unread_by(folder / ENCODERS, path) for folder in folders)
        ]
        return _error(
            f"the encoders never learned {', '.join(f'{names[c]} ({c})' for c in unlearned)}: their training pairs "
            f"had none of its letters; train them with it in `pairs.languages` (docs/pipeline.md, *Kannada*)"
            + "".join(f", or fly the zero-shot reference agent: --curriculum {c}" for c in sorted(readers))
        )
    zero_shot = list(dict.fromkeys(w.language for w in path.waypoints if w.language not in record["languages"]))
    if zero_shot:
        added = [c for c in zero_shot if c in guidance.added_languages]
        how = (
            "its encoders read it through the character table add-language trained for it, the agent untouched"
            if added == zero_shot
            else "its encoders learned the language, so it flies it by their embeddings alone"
        )
        print(f"zero-shot: the {curriculum} agent never trained on {', '.join(names[c] for c in zero_shot)}; {how}")
    untrained = untrained_parts(record, path)
    if untrained:
        print(
            f"warning: the {curriculum} agent never trained on {', '.join(untrained)}; the generated "
            "curriculum trains every region and leg (--curriculum generated)",
            file=sys.stderr,
        )
    print(f"flying the {record['algo']} agent of curriculum {curriculum!r} (env seed {args.seed}): {path}")

    def reached(step: int, waypoint) -> None:
        print(f"  step {step:4d}: reached {waypoint.text} ({waypoint.region}, {waypoint.language})")

    flight = fly(model, guidance, path, seed=args.seed, record_frames=args.gif is not None, on_waypoint=reached)
    r = flight.result
    print(f"{flight.outcome}")
    keeping = (
        "kept to the path (faithful)"
        if flight.faithful
        else f"strayed off the path ({flight.longest_stray} steps in a row outside it: not faithful)"
        if r.success
        else f"{flight.off_path_steps} steps off the path"
    )
    print(
        f"{keeping}; waypoints {r.waypoints_reached}/{r.path_length}, {r.steps} steps, the paper's reward "
        f"{r.reward:.1f} (paper reading; strict reading {r.reward_strict:.1f})"
    )
    if args.gif is not None:
        write_gif(flight_images(flight, path, f"{curriculum} agent, env seed {args.seed}"), args.gif)
        print(f"wrote {args.gif}")
    return 0 if r.success else 1


def _phrases(args: argparse.Namespace) -> int:
    from pipeline.grid.regions import REGIONS

    lexicon = default_lexicon()
    languages = lexicon.check_languages([args.language]) if args.language else lexicon.languages
    print("| region | " + " | ".join(f"{lexicon.language_names[c]} ({c})" for c in languages) + " |")
    print("|---" * (len(languages) + 1) + "|")
    for region in REGIONS:
        print(f"| {region} | " + " | ".join(lexicon.phrase(region, c) for c in languages) + " |")
    return 0


def _suite_of(curriculum: str, suite: str):
    """``(params, the curriculum's params, the suite's paths)`` for a curriculum of params.yaml and one of
    its evaluation suites; or, for an unknown one, the exit status of the error printed."""
    from pipeline.config.params import ParamsError, load_params
    from pipeline.evaluation.plan import evaluation_suites

    try:
        params = load_params()
    except ParamsError as error:
        return _error(error)
    if curriculum not in params.curricula:  # its suites come from params.yaml
        return _error(
            ValueError(f"unknown curriculum {curriculum!r}; curricula (params.yaml): {', '.join(params.curricula)}")
        )
    course = params.curriculum(curriculum)
    suites = evaluation_suites(course.languages, course.suites, params.evaluate)
    if suite not in suites:
        return _error(ValueError(f"unknown suite {suite!r} for {curriculum}; its suites: {', '.join(suites)}"))
    return params, course, suites[suite].entries


def _off_path(args: argparse.Namespace) -> int:
    from pipeline.evaluation.evaluate import episode_seed

    found = _suite_of(args.curriculum, args.suite)
    if isinstance(found, int):
        return found
    params, _, entries = found
    loaded = _load_agent(args.curriculum)
    if isinstance(loaded, int):
        return loaded
    model, _, guidance, _ = loaded
    import gymnasium as gym
    import numpy as np
    from tqdm import tqdm

    from pipeline.embedding.guidance import make_guided_env
    from pipeline.evaluation.offpath import (
        BOTTOM_CORNERS,
        corner_clearance,
        fly_reward_split,
        off_path_table,
        reward_split_table,
    )
    from pipeline.grid.regions import LANDED_Y, PAD_Y, REGION_H

    def policy(observation):
        return model.predict(observation, deterministic=True)[0]

    flights, seeds, envs = [], [], {}
    with tqdm(total=len(entries) * args.episodes, desc=f"{args.curriculum} on {args.suite}", unit="flight") as bar:
        for number, entry in enumerate(entries):
            languages = tuple(sorted(set(entry.path.languages)))
            if languages not in envs:
                envs[languages] = make_guided_env(languages, guidance)
            for episode in range(args.episodes):
                seeds.append(episode_seed(params.seed, number, episode))
                flights.append((entry.path, *fly_reward_split(envs[languages], policy, entry.path, seed=seeds[-1])))
                bar.update()
    for env in envs.values():
        env.close()
    print(off_path_table((path, result.trajectory) for path, result, _ in flights))
    print()
    print(reward_split_table(flights))
    env = gym.make("GuidedLunarLander-v0")  # the terrain of a seed is LunarLander's
    clearance = corner_clearance(env, seeds)
    env.close()
    print(
        f"\nThe corners into bottom center from middle left and right (x = {BOTTOM_CORNERS[0]:.2f}, "
        f"{BOTTOM_CORNERS[1]:.2f}; y = {REGION_H:.2f}) above the terrain of these flights, left and right: median "
        f"{np.median(clearance[:, 0]):.2f} and {np.median(clearance[:, 1]):.2f}, least {clearance[:, 0].min():.2f} "
        f"and {clearance[:, 1].min():.2f} world units (a landed lander's body is {LANDED_Y - PAD_Y:.2f} above the pad)."
    )
    return 0


def _same_start(args: argparse.Namespace) -> int:
    found = _suite_of(args.curriculum, args.suite)
    if isinstance(found, int):
        return found
    params, course, entries = found
    from pipeline.evaluation.evaluate import AGENT, condition_flyer, fly_suites
    from pipeline.evaluation.parting import parting_table, partings

    agent = None
    if args.condition == AGENT:
        loaded = _load_agent(args.curriculum)
        if isinstance(loaded, int):
            return loaded
        model, _, guidance, _ = loaded
        agent = (model, guidance)
    envs, policy = condition_flyer(args.condition, course.languages, agent)
    flown = {args.suite: entries}
    records = fly_suites(envs, policy, flown, args.episodes, params.seed, args.condition, same_start=True)
    for env in envs:
        env.close()
    print(f"{args.condition} ({args.curriculum}) on {args.suite}, each episode's paths flown from one env seed:")
    print(parting_table(partings(records)))
    return 0


def _ship(args: argparse.Namespace) -> int:
    from pipeline.config.params import load_params
    from pipeline.training.shipped import SHIPPED, ship

    try:
        curricula = list(load_params().curricula)
        unknown = sorted(set(args.curricula or []) - set(curricula))
        if unknown:
            return _error(f"unknown curricula {', '.join(unknown)}; curricula (params.yaml): {', '.join(curricula)}")
        manifest = ship(args.curricula or curricula)
    except FileNotFoundError as error:
        return _error(error)
    print(f"shipped {', '.join(manifest['agents'])} and their encoders in {SHIPPED}")
    return 0


def _write_json(file: str, document, indent: int) -> None:
    with open(file, "w", encoding="utf-8") as f:
        f.write(json.dumps(document, indent=indent, ensure_ascii=False) + "\n")


def _compare(args: argparse.Namespace) -> int:
    from pipeline.config.params import load_params
    from pipeline.results.protocols import confirmation_targets
    from pipeline.results.runs import CompareError, exp_show_document, run_folders, select_runs
    from pipeline.results.selection import select
    from pipeline.results.summaries import paired_summary, per_path_summary, summary_document, zero_shot_summary
    from pipeline.results.tables import (
        averages_markdown,
        comparison_markdown,
        encoders_markdown,
        paired_table,
        per_path_markdown,
        selection_table,
        summary_markdown,
        targets_markdown,
        zero_shot_table,
    )

    try:
        if args.blocks:
            return _blocks(args.write)
        if args.write:
            raise CompareError("--write writes the blocks: give it with --blocks")
        if args.against and not args.per_path:
            raise CompareError("--against pairs runs with those of --per-path: give both")
        if args.zero_shot and not args.per_path:
            raise CompareError("--zero-shot reads the runs' reports/eval folders: give them with --per-path")
        if args.select:
            if not args.default:
                raise CompareError("--select needs --default NAME: which candidate is today's defaults")
            candidates = {}
            for given in args.select:
                name, equals, pattern = given.partition("=")
                if not equals or not name or not pattern:
                    raise CompareError(f"--select {given!r}: give NAME=FOLDERS, such as ppo='runs/ppo/seed*/eval'")
                candidates[name] = run_folders(pattern)
                if not candidates[name]:
                    raise CompareError(f"--select {given!r} names no folder")
            print(selection_table(select(candidates, args.default)))
            return 0
        if args.per_path:
            runs = {label: folder for pattern in args.per_path for label, folder in run_folders(pattern).items()}
            if not runs:
                raise CompareError(f"--per-path names no folder: {' '.join(args.per_path)}")
            if args.against:
                baseline = {label: f for pattern in args.against for label, f in run_folders(pattern).items()}
                print(paired_table(paired_summary(runs, baseline)))
                return 0
            summary = zero_shot_summary(runs, args.zero_shot) if args.zero_shot else per_path_summary(runs)
            if args.summary is not None:
                _write_json(args.summary, summary, indent=2)
            if args.zero_shot:
                print(zero_shot_table(summary))
                return 0
            print(per_path_markdown(summary))
            if args.targets:
                print("\n" + targets_markdown(summary, confirmation_targets(load_params().curricula)))
            return 0
        if args.input is None:
            document = exp_show_document(all_commits=args.experiments is not None)
        else:
            document = []  # several files: their runs one after the other, in the order given
            for file in args.input:
                try:
                    with open(file, encoding="utf-8") as f:
                        document += json.load(f)
                except (OSError, json.JSONDecodeError, TypeError) as error:
                    raise CompareError(f"cannot read {file} as `dvc exp show --json` output: {error}") from None
        if args.experiments is not None:
            document = select_runs(document, args.experiments)
            if args.save is not None:
                _write_json(args.save, document, indent=1)
        if args.encoders:
            print(encoders_markdown(document))
        elif args.seeds:
            summary = summary_document(document)
            if args.summary is not None:
                _write_json(args.summary, summary, indent=2)
            print(summary_markdown(summary))
        else:
            print(averages_markdown(document) if args.averages else comparison_markdown(document))
    except CompareError as error:
        return _error(error)
    return 0


def _bundle(args: argparse.Namespace) -> int:
    """``bundle``: a folder of a trial's records into one file, or back."""
    from pipeline.results.runs import BUNDLE_SUFFIX, CompareError, pack_folder, unpack_folder

    path = Path(args.path)
    try:
        if args.unpack:
            if not path.name.endswith(BUNDLE_SUFFIX):
                raise CompareError(f"--unpack reads a *{BUNDLE_SUFFIX} file, not {path}")
            into = Path(args.into) if args.into else path.with_name(path.name.removesuffix(BUNDLE_SUFFIX))
            unpack_folder(path, into)
            print(f"unpacked {path} into {into}")
            return 0
        if not path.is_dir():
            raise CompareError(f"{path} is not a folder")
        bundle = path.with_name(path.name + BUNDLE_SUFFIX)
        print(f"{pack_folder(path, bundle)} files of {path} in {bundle}")
    except CompareError as error:
        return _error(error)
    return 0


def _terrain_effect(args: argparse.Namespace) -> int:
    """``terrain-effect``: the paper's suites on this project's terrain and on LunarLander's own."""
    from pipeline.config.params import load_params
    from pipeline.core.machine import machine_description, use_torch_threads
    from pipeline.results.terrain_effect import terrain_effect, terrain_effect_table
    from pipeline.training.shipped import ENCODERS, SHIPPED

    use_torch_threads()
    params = load_params()
    agents = Path(args.agents) if args.agents else SHIPPED
    encoders = Path(args.encoders) if args.encoders else agents / ENCODERS
    rows = terrain_effect(params, agents, encoders, args.episodes, args.curricula)
    if args.save:
        record = {
            "machine": machine_description(),
            "agents": agents.as_posix(),
            "episodes": args.episodes,
            "rows": rows,
        }
        _write_json(args.save, record, indent=1)
    print(
        f"Machine: {machine_description()}. The agents of {agents}, the scripted pilot; {args.episodes} flights a "
        f"path from the evaluation's env seeds (seed {params.seed}), the same on both terrains; success and "
        "faithful with their Wilson intervals over the flights, the paper reading's mean reward.\n"
    )
    print(terrain_effect_table(rows))
    return 0


def _reward_ceiling(args: argparse.Namespace) -> int:
    """``reward-ceiling``: the best score a flight that keeps to each paper path gets, per reading."""
    from pipeline.config.params import load_params
    from pipeline.core.machine import machine_description
    from pipeline.results.reward_ceiling import CEILING_GAINS, reward_ceiling, reward_ceiling_table

    params = load_params()
    rows = reward_ceiling(args.episodes, params.seed)
    if args.save:
        record = {"machine": machine_description(), "episodes": args.episodes, "gains": len(CEILING_GAINS)}
        record["rows"] = rows
        _write_json(args.save, record, indent=1)
    print(
        f"Machine: {machine_description()}. The scripted pilot with {len(CEILING_GAINS)} gains, {args.episodes} "
        f"flights each a path from the evaluation's env seeds (seed {params.seed}); a ceiling is the best faithful "
        "flight's reward.\n"
    )
    print(reward_ceiling_table(rows))
    return 0


def _add_language(args: argparse.Namespace) -> int:
    """``add-language``: a language added to trained encoders (``pipeline.add_language``)."""
    from pipeline.add_language import LANGUAGES_HOME, add_language, base_encoders
    from pipeline.config.params import ParamsError, load_params
    from pipeline.core.errors import PipelineError
    from pipeline.core.machine import use_torch_threads

    try:
        pairs = args.pairs if args.pairs is not None else load_params().pairs.per_language
        if pairs < 2 or args.test_pairs < 18:
            raise ValueError(
                f"--pairs must be at least 2 and --test-pairs at least 18, not {pairs} and {args.test_pairs}"
            )
        use_torch_threads()
        base = args.encoders or base_encoders()
        into = args.into or LANGUAGES_HOME / args.language
        record = add_language(args.language, base, into, pairs, args.test_pairs, args.seed, args.episodes)
    except (PipelineError, ParamsError, ValueError, OSError) as error:
        return _error(error)
    aligned = ", ".join(f"{code} {a['same_region']:.2f}" for code, a in record["alignment"].items())
    print(
        f"add-language: {record['name']} ({record['language']}) added to {base} in {into}: {record['pairs']} "
        f"pairs, best epoch {record['training']['best_epoch']}; on {record['test_pairs']} test pairs: accuracy "
        f"{record['pair_accuracy']:.3f}, ROC AUC {record['pair_roc_auc']:.3f}, text-to-image retrieval "
        f"{record['retrieval_top1']:.3f}; cosine to the same region's phrase: {aligned}; {record['wall_time_s']:.0f} s"
    )
    return 0


def _cross_language(args: argparse.Namespace) -> int:
    """``cross-language``: agents on the same routes written in other languages, and the alignment."""
    from pipeline.config.params import load_params
    from pipeline.core.machine import machine_description, use_torch_threads
    from pipeline.embedding.guidance import Guidance
    from pipeline.results.languages import OWN, alignment_rows, alignment_table, flights_table, language_flights
    from pipeline.training.shipped import ENCODERS, SHIPPED

    use_torch_threads()
    params = load_params()
    lexicon = default_lexicon()
    unknown = [c for c in args.languages if c not in lexicon.languages]
    if unknown:
        return _error(f"unknown language(s) {', '.join(unknown)}; the lexicon's: {', '.join(lexicon.languages)}")
    agents = Path(args.agents) if args.agents else SHIPPED
    encoders = Path(args.encoders) if args.encoders else agents / ENCODERS
    writings = [OWN, *args.languages]
    rows = [
        row for c in args.curricula for row in language_flights(agents / c, encoders, writings, args.episodes, params)
    ]
    alignment = alignment_rows(Guidance(encoders), args.alignment or args.languages)
    if args.save:
        record = {"machine": machine_description(), "agents": agents.as_posix(), "encoders": encoders.as_posix()}
        _write_json(args.save, {**record, "episodes": args.episodes, "flights": rows, "alignment": alignment}, indent=1)
    print(f"Machine: {machine_description()}; {args.episodes} flights a route, the evaluation's env seeds.\n")
    print(flights_table(rows) + "\n\n" + alignment_table(alignment))
    return 0


def _few_shot(args: argparse.Namespace) -> int:
    """``few-shot``: a language added from few pairs, and the agents flying it."""
    from pipeline.add_language import few_shot, few_shot_figure
    from pipeline.core.machine import use_torch_threads
    from pipeline.results.languages import few_shot_table
    from pipeline.training.shipped import SHIPPED

    use_torch_threads()
    agents = Path(args.agents) if args.agents else SHIPPED
    record = few_shot(args.language, args.pairs, agents, args.curricula, args.episodes, args.collect_episodes)
    if args.save:
        _write_json(args.save, record, indent=1)
    if args.figure:
        few_shot_figure(record, Path(args.figure))
    print(few_shot_table(record))
    return 0


def _protocol(args: argparse.Namespace) -> int:
    """``protocol``: the ``dvc exp run`` command of a confirmation seed or the paper protocol."""
    import yaml

    from pipeline.config.params import PARAMS_FILE, load_params
    from pipeline.results.protocols import protocol_command
    from pipeline.results.runs import CompareError

    load_params()  # the defaults must be valid params first
    with open(PARAMS_FILE, encoding="utf-8") as file:
        defaults = yaml.safe_load(file)
    try:
        print(protocol_command(defaults, args.protocol, args.seed))
    except CompareError as error:
        return _error(error)
    return 0


def _blocks(write: bool) -> int:
    """``compare --blocks``: the README's and docs' result tables against the records they are made from."""
    from pipeline.results.blocks import stale_blocks

    root = project_root(Path.cwd().resolve())
    if root is None:
        return _error("compare --blocks runs in the project's folder (where params.yaml and dvc.yaml are)")
    stale = stale_blocks(root, write=write)
    for block in stale:
        print(f"{'written' if write else 'differs'}: {block}")
    if not stale:
        print("every block is what its records make")
    missing = [block for block in stale if block.endswith("(no such block)")]
    return 1 if (stale and not write) or missing else 0


def _sweep(args: argparse.Namespace) -> int:
    """``sweep``: a grid of experiments as Ray tasks (``pipeline.cluster.sweep``)."""
    from pipeline.cluster.sweep import SweepSettings, run_sweep
    from pipeline.core.errors import PipelineError

    root = project_root(Path.cwd().resolve())
    if root is None:
        return _error("sweep runs in the project's folder (where params.yaml and dvc.yaml are)")
    try:
        import ray  # noqa: F401 - the optional extra
    except ImportError:
        return _error("the sweep needs Ray: `pip install -e '.[cluster]'` (.ci/setup installs it)")
    given = {f.name: getattr(args, f.name, None) for f in dataclasses.fields(SweepSettings)}
    settings = SweepSettings(**{name: value for name, value in given.items() if value is not None})
    try:
        return run_sweep(settings, root, out=lambda line: print(line, flush=True))
    except PipelineError as error:
        return _error(error)


def _error(error: Exception | str) -> int:
    """A user's mistake (bad instruction, missing agent, no experiments): its message, exit status 2."""
    print(f"error: {error}", file=sys.stderr)
    return 2


def _seed(text: str) -> int:
    """An argparse type: an env seed, an integer in [0, 2**32 - 1]."""
    from pipeline.config.params import MAX_SEED

    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"must be an integer in [0, {MAX_SEED}], not {text[:80]!r}")
    return value


def project_root(start: Path) -> Path | None:
    """The project folder that holds ``start`` (the nearest with ``params.yaml`` and ``dvc.yaml``)."""
    for folder in (start, *start.parents):
        if (folder / "params.yaml").is_file() and (folder / "dvc.yaml").is_file():
            return folder
    return None


def _add_suite_arguments(parser: argparse.ArgumentParser, episodes: int, what: str) -> None:
    """``--curriculum``, ``--suite`` and ``--episodes``: the commands that fly one of a curriculum's suites."""
    parser.add_argument("--curriculum", default="generated", help="a curriculum of params.yaml (default: generated)")
    parser.add_argument("--suite", default="seen", help="one of the curriculum's evaluation suites (default: seen)")
    parser.add_argument("--episodes", type=_positive, default=episodes, help=f"{what} (default {episodes})")


def _positive(text: str) -> int:
    """An argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, not {text!r}")
    return value


def main(argv: list[str] | None = None) -> int:
    from pipeline import __version__

    parser = argparse.ArgumentParser(prog="guided-lander", description=__doc__)
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)

    bench = commands.add_parser("bench", help="measure steps/s side by side (see pipeline/results/bench.py)")
    bench.add_argument(
        "what",
        choices=["env", "encoders", "agents", "evaluate"],
        help="env: plain vs guided env, frames vs Gymnasium's render; encoders: CNN and GRU latency; "
        "agents: guided observations and SAC training vs the plain lander; evaluate: the evaluate "
        "stage's flights one at a time vs batched",
    )
    bench.add_argument("--steps", type=_positive, default=3000, help="steps per round (default 3000)")
    bench.add_argument("--rounds", type=_positive, default=5, help="interleaved rounds (default 5)")
    bench.add_argument("--seed", type=int, default=0)
    bench.add_argument("--save", metavar="FILE", help="also write the run (machine, commit, output) as JSON")
    bench.set_defaults(run=_bench)

    pilot = commands.add_parser("pilot", help="fly the scripted pilot on the training and evaluation paths")
    pilot.add_argument("--seeds", type=_positive, default=10, help="episodes per path (default 10)")
    pilot.add_argument("--first-seed", type=int, default=0)
    pilot.add_argument("--noise", type=float, default=0.0, help="action noise std (default 0)")
    pilot.add_argument(
        "--lengths",
        action="store_true",
        help="instead: --seeds random routes of each allowed length (3 to 8 waypoints), steps against the limit",
    )
    pilot.add_argument(
        "--terrain",
        action="store_true",
        help="instead: the air the terrain leaves in the bottom regions over --seeds maps (env seeds from 0)",
    )
    pilot.set_defaults(run=_pilot)

    fly = commands.add_parser(
        "fly",
        help="fly a trained agent on any instruction",
        description="Fly the trained agent of a curriculum on an instruction (your own run's, in "
        "models/agents/<curriculum>, made by `dvc repro`; else the shipped reference agent, models/shipped): "
        "an instruction is waypoints separated by commas, each in a language of the lexicon (`guided-lander "
        "phrases`), from "
        "'top center' to 'bottom center'. Prints each waypoint as it is reached, the paper's reward and the "
        "outcome; exit status 0 on success, 1 on a failed flight, 2 on any user or set-up error (a bad "
        "instruction, an unknown curriculum, a missing or damaged agent, an unwritable GIF path), checked "
        "before flying.",
    )
    fly.add_argument("instruction", help='e.g. "top center, మధ్య కుడి, நடு மையம், bottom center"')
    fly.add_argument(
        "--curriculum",
        help="which trained agent flies: a curriculum of params.yaml or of the shipped agents (default: "
        f"{FLY_CURRICULUM}, trained on drawn routes in four languages: the one that follows new instructions; "
        f"for an instruction in a language its encoders never learned, a zero-shot reference agent of "
        f"{ZERO_SHOT} whose encoders did)",
    )
    fly.add_argument("--seed", type=_seed, default=0, help="env seed: terrain and initial push (default 0)")
    fly.add_argument("--gif", metavar="FILE.gif", type=_gif_file, help="also write the flight as a GIF")
    fly.set_defaults(run=_fly)

    phrases = commands.add_parser("phrases", help="list the region phrases an instruction may use")
    languages = ", ".join(default_lexicon().languages)
    phrases.add_argument("language", nargs="?", help=f"one language code ({languages}); default: all")
    phrases.set_defaults(run=_phrases)

    off_path = commands.add_parser(
        "off-path",
        help="where a trained agent's flights leave the path, and where the rest of the paper's reward goes",
        description="Fly the trained agent of a curriculum on one of its evaluation suites (the evaluate "
        "stage's episode seeds) and print, per leg and region off the path, the steps the paper's reward "
        "charges -1 for and how deep into that region they go, then, per successful flight, what each of the "
        "reward's costs took (off the path, settling on the pad, touching down, no progress in the air, "
        "tilt; pipeline/evaluation/offpath.py).",
    )
    _add_suite_arguments(off_path, episodes=3, what="episodes per path")
    off_path.set_defaults(run=_off_path)

    same_start = commands.add_parser(
        "same-start",
        help="whether the instruction is what a policy flies by: every path of a suite from the same start",
        description="Fly every path of one of a curriculum's evaluation suites from the same env seeds (episode e "
        "of every path from one seed), so that flights differ in their instruction alone, and print how many "
        "pairs of flights part (come more than 1 world unit apart) and how soon: a text-blind policy flies them "
        "alike (pipeline/evaluation/parting.py).",
    )
    _add_suite_arguments(same_start, episodes=2, what="episodes (start seeds) per path")
    same_start.add_argument(
        "--condition",
        choices=("agent", "pilot", "tour"),
        default="agent",
        help="the curriculum's trained agent, the scripted pilot or the text-blind tour (default: agent)",
    )
    same_start.set_defaults(run=_same_start)

    ship_command = commands.add_parser(
        "ship",
        help="copy the current run's agents and encoders to models/shipped (after a new reference run)",
        description="Copy models/agents/<curriculum> of every curriculum in params.yaml and models/encoders to "
        "models/shipped, with their DVC hashes in models/shipped/shipped.json (they must equal dvc.lock's). "
        f"A zero-shot reference ({ZERO_SHOT}/<language>) is this folder shipped with --curricula in the "
        "workspace of the experiment whose encoders learned the language (docs/pipeline.md).",
    )
    ship_command.add_argument(
        "--curricula", nargs="+", metavar="CURRICULUM", help="ship only these (default: all of params.yaml)"
    )
    ship_command.set_defaults(run=_ship)

    terrain = commands.add_parser(
        "terrain-effect",
        help="the paper's suites flown on this project's terrain and on LunarLander's own, nothing retrained",
    )
    terrain.add_argument("--episodes", type=_positive, default=5, help="flights a path (default 5)")
    terrain.add_argument("--agents", metavar="DIR", help="agents to fly, one folder a curriculum (default: shipped)")
    terrain.add_argument("--encoders", metavar="DIR", help="their encoders (default: <agents>/encoders)")
    terrain.add_argument("--curricula", nargs="+", metavar="CURRICULUM", help="default: the paper curricula")
    terrain.add_argument("--save", metavar="FILE", help="also write the rows as JSON (the record its docs table reads)")
    terrain.set_defaults(run=_terrain_effect)

    ceiling = commands.add_parser(
        "reward-ceiling",
        help="the best reward a flight that keeps to each path of the paper's tables gets, beside the paper's SAC",
    )
    ceiling.add_argument("--episodes", type=_positive, default=5, help="flights a path and gains (default 5)")
    ceiling.add_argument("--save", metavar="FILE", help="also write the rows as JSON (the record its docs table reads)")
    ceiling.set_defaults(run=_reward_ceiling)

    adding = commands.add_parser(
        "add-language",
        help="add a language to trained encoders (its own character table), no agent retrained",
        description="Adds a language of pipeline/language/lexicon.json to trained encoders: trains its own "
        "character table on image-text pairs of it, every trained weight frozen, so the agents fly it unchanged "
        "and the other languages' embeddings stay byte for byte (docs/design.md, *Adding a language*).",
    )
    adding.add_argument("language", help="the language's code in pipeline/language/lexicon.json (e.g. kn)")
    adding.add_argument("--pairs", type=int, help="image-text pairs to learn from (default pairs.per_language)")
    adding.add_argument("--test-pairs", type=int, default=270, help="pairs to measure it on (default 270)")
    adding.add_argument("--encoders", type=Path, help="the base encoders (default: your run's, else the shipped)")
    adding.add_argument("--into", type=Path, help="the encoders folder written (default models/languages/<code>)")
    adding.add_argument("--seed", type=int, help="default: params.yaml's")
    adding.add_argument(
        "--episodes", type=_positive, help="pilot episodes the frames come from (default collect.episodes)"
    )
    adding.set_defaults(run=_add_language)

    cross = commands.add_parser(
        "cross-language",
        help="agents on the same routes written in other languages beside their own, and the encoders' alignment",
    )
    cross.add_argument("--languages", nargs="+", default=["en", "ta", "ml", "kn"], help="writings besides its own")
    cross.add_argument("--curricula", nargs="+", default=["telugu"], help="agents (default: telugu)")
    cross.add_argument("--agents", metavar="DIR", help="agents' folder (default: the shipped)")
    cross.add_argument("--encoders", metavar="DIR", help="their encoders (default: <agents>/encoders)")
    cross.add_argument("--alignment", nargs="+", metavar="LANGUAGE", help="languages of the cosine table")
    cross.add_argument("--episodes", type=_positive, default=4, help="flights a route (default 4)")
    cross.add_argument("--save", metavar="FILE", help="also write the rows as JSON")
    cross.set_defaults(run=_cross_language)

    few = commands.add_parser(
        "few-shot", help="add a language from few pairs (add-language) and fly the agents on routes written in it"
    )
    few.add_argument("language")
    few.add_argument("--pairs", nargs="+", type=_positive, default=[25, 50, 100, 200, 876])
    few.add_argument("--curricula", nargs="+", default=["telugu", "multi", "generated"])
    few.add_argument(
        "--agents", metavar="DIR", help="agents' folder, its encoders in <DIR>/encoders (default: shipped)"
    )
    few.add_argument("--episodes", type=_positive, default=4, help="flights a route (default 4)")
    few.add_argument(
        "--collect-episodes", type=_positive, help="pilot episodes for the frames (default collect.episodes)"
    )
    few.add_argument("--save", metavar="FILE", help="also write the record as JSON")
    few.add_argument("--figure", metavar="PNG", help="also draw the figure")
    few.set_defaults(run=_few_shot)

    protocol = commands.add_parser(
        "protocol",
        help="the `dvc exp run` command of a confirmation seed or of the paper protocol (docs/evaluation.md)",
        description="Prints the command that runs one seed of a protocol on this params.yaml: 'confirmation' (its "
        "seeds and holdout, which no default was chosen on) or 'paper' (the paper's protocol, seed 5).",
    )
    protocol.add_argument("protocol", choices=["confirmation", "paper"])
    protocol.add_argument("--seed", type=int, help="confirmation: one of its seeds (5-9)")
    protocol.set_defaults(run=_protocol)

    bundle = commands.add_parser(
        "bundle",
        help="a folder of records into one <folder>.files.json (as reports/trials/ keeps them), or --unpack it",
    )
    bundle.add_argument("path", help="the folder; with --unpack, the .files.json file")
    bundle.add_argument("--unpack", action="store_true", help="write the file's folder back")
    bundle.add_argument("--into", metavar="DIR", help="with --unpack: where (default: beside it, without .files.json)")
    bundle.set_defaults(run=_bundle)

    compare = commands.add_parser(
        "compare",
        help="SAC / PPO / DDPG tables from `dvc exp show --json`",
        description="After `dvc exp run --queue -S algo=sac,ppo,ddpg` and `dvc queue start`: the paper's "
        "three-algorithm tables (per curriculum and suite) as Markdown, from the experiments' evaluations.",
    )
    compare.add_argument(
        "--input",
        metavar="FILE",
        action="append",
        help="a saved `dvc exp show --json` (default: run it); given again, the files' runs are taken together",
    )
    compare.add_argument(
        "--experiments",
        metavar="PATTERN",
        help="only the experiments named like PATTERN (shell-style: 'pilot20k-seed*'), on any commit, not the "
        "workspace or the commits they were queued on: a trial's runs",
    )
    compare.add_argument(
        "--save", metavar="FILE", help="with --experiments: also write the runs chosen, a document --input reads"
    )
    compare.add_argument(
        "--seeds",
        action="store_true",
        help="after `dvc exp run --queue -S seed=1,2,3,4`: per algorithm and suite, the mean over seeds with "
        "its 95%% bootstrap interval (success, faithful success, reward; ablations and pilot beside)",
    )
    compare.add_argument(
        "--per-path",
        metavar="FOLDER",
        nargs="+",
        help="runs' reports/eval folders (one a seed, the same paths; FILE.files.json:GLOB for folders inside a "
        "bundle, as reports/trials/ keeps them): faithful success and success per path, "
        "mean and interquartile mean with 95%% stratified-bootstrap intervals over seeds and paths",
    )
    compare.add_argument(
        "--against",
        metavar="FOLDER",
        nargs="+",
        help="with --per-path: other runs' reports/eval folders, the same seeds in the same order; per suite, the "
        "difference of the two sides paired by seed and path, with its 95%% interval",
    )
    compare.add_argument(
        "--select",
        metavar="NAME=FOLDERS",
        action="append",
        help="round 2's selection rule (docs/evaluation.md): a candidate's runs' reports/eval folders (as "
        "--per-path takes them, the development seeds in order); given again, another candidate",
    )
    compare.add_argument("--default", metavar="NAME", help="with --select: the candidate that is today's defaults")
    compare.add_argument("--summary", metavar="FILE", help="with --seeds or --per-path: also write the summary as JSON")
    compare.add_argument(
        "--targets",
        action="store_true",
        help="with --per-path: the confirmation run's targets (every region; the paper's SAC reward) beside the means",
    )
    compare.add_argument(
        "--zero-shot",
        metavar="LANGUAGE",
        help="with --per-path: the suites written in LANGUAGE (a lexicon code, such as kn), which the agent never "
        "trained on, beside the same routes in its own languages, and the ratio of the two",
    )
    compare.add_argument(
        "--averages", action="store_true", help="one table of the suites' averages instead of one per suite"
    )
    compare.add_argument(
        "--encoders",
        action="store_true",
        help="each run's encoder measures (retrieval per language) and their mean over runs: runs that stop at "
        "the encoders (`dvc exp run embedding_report`) too",
    )
    compare.add_argument(
        "--blocks",
        action="store_true",
        help="the result tables of README.md and docs/ (each between <!-- name --> and <!-- /name -->) made "
        "again from the committed records: says which differ (exit status 1); with --write, writes them",
    )
    compare.add_argument("--write", action="store_true", help="with --blocks: write the blocks that differ")
    compare.set_defaults(run=_compare)

    sweep = commands.add_parser(
        "sweep",
        help="a grid of `dvc exp run -S` overrides, each experiment a task on a Ray cluster, pulled back here",
        description="Each experiment of the grid (every combination of the -S values) runs on a Ray worker: a clean "
        "clone of this commit, `dvc exp run`, `dvc exp push` to the git and DVC remotes; then the sweep pulls them "
        "(`dvc exp pull`) and writes their comparison and a summary. Experiments already on the git remote are "
        "skipped; a task whose worker dies runs again and its training resumes from its checkpoints.",
    )
    sweep.add_argument(
        "targets", nargs="*", help="stages to run (`dvc exp run`'s targets; default: the whole pipeline)"
    )
    sweep.add_argument(
        "-S",
        "--set-param",
        dest="overrides",
        metavar="KEY=V1,V2",
        action="append",
        required=True,
        help="one axis of the grid: values separated by commas, or range(a,b); given again, another axis",
    )
    sweep.add_argument("--name", dest="prefix", default="sweep", help="the experiments' name prefix (default: sweep)")
    sweep.add_argument(
        "--address",
        help="the Ray cluster: auto (the one this machine joined with `ray start`) or ray://HOST:10001; "
        "default: a Ray started on this machine for the sweep",
    )
    sweep.add_argument("--num-cpus", type=_positive, help="without --address: the local Ray's CPUs (default: all)")
    sweep.add_argument("--cpus-per-task", type=float, default=2, help="CPUs each experiment asks for (default 2)")
    sweep.add_argument("--gpus-per-task", type=float, default=0, help="GPUs each experiment asks for (default 0)")
    sweep.add_argument("--retries", type=int, default=3, help="runs again of a task whose worker died (default 3)")
    sweep.add_argument("--git-remote", default="origin", help="the git remote the workers clone and push to")
    sweep.add_argument("--dvc-remote", help="the DVC remote for the outputs (default: the project's default remote)")
    sweep.add_argument(
        "--checkpoints",
        metavar="DIR",
        help="the trainings' checkpoint folder, shared by the workers (default: $GUIDED_LANDER_CHECKPOINTS, "
        "else ~/.cache/guided-lander/checkpoints)",
    )
    sweep.add_argument(
        "--workdir",
        metavar="DIR",
        default=None,
        help="each worker's folder for its clones and logs (default: the temporary folder's guided-lander-sweep)",
    )
    sweep.add_argument("--report", metavar="FILE", help="write the comparison there instead of to the screen")
    sweep.add_argument("--summary", metavar="FILE", help="also write the summary (a row a task) as JSON")
    sweep.set_defaults(run=_sweep)

    args = parser.parse_args(argv)
    root = project_root(Path.cwd())
    if root is not None:  # the project's files are found from any folder inside it
        os.chdir(root)
    try:
        return args.run(args)
    except InstructionError as error:
        return _error(error)
    except BrokenPipeError:  # the reader stopped early (`guided-lander phrases | head -1`): no traceback
        # Python flushes stdout again at exit; point it at /dev/null so that flush cannot fail too.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
