"""A typed, validated view of ``params.yaml``.

Every stage calls :func:`load_params` first, so that a wrong value stops the pipeline before any
work with a message that names the key and the values it allows.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import yaml

from pipeline.config.algorithms import ALGORITHMS, BACKENDS, RESERVED_HYPERPARAMETERS  # noqa: F401  (re-exported)
from pipeline.core.errors import PARAMS_FILE, ParamsError, PipelineError  # noqa: F401  (re-exported)
from pipeline.grid.regions import REGION_H
from pipeline.grid.routes import MAX_WAYPOINTS, MIN_WAYPOINTS
from pipeline.language.lexicon import InstructionError, default_lexicon
from pipeline.language.suites import suite_languages, suite_names

SPLITS = ("train", "validation", "test")
MAX_EPISODES_PER_PATH = 1000  # evaluation episode numbers get 3 digits of the env seed
MAX_SEED = 2**32 - 1  # numpy's and Stable-Baselines3's seeding takes 32 bits
MAX_DOWNSAMPLE = 200  # the frame's height: beyond it the pooled frame has no pixel row left
MAX_HOLDOUT_PATHS = 500  # paths numbered below 1000, like the paper's, in the evaluation seeds
# Upper bounds that stop a typo (1e12 for 1e6) before it allocates or runs for ever, each far above
# what a paper-scale run needs (the paper trains up to 50 million env steps: 1e8 passes).
MAX_STEPS = 1_000_000_000  # env steps of a training, between evaluations, between checkpoints
MAX_EPISODES = 1_000_000  # pilot episodes of collect
MAX_FRAMES_PER_REGION = 100_000  # 900,000 PNG frames in all
MAX_PAIRS = 10_000_000  # pairs per language
MAX_EPOCHS = 100_000
MAX_BATCH = 1_000_000
MAX_ENVS = 1024
MAX_ACTION_NOISE = 2.0  # a noise's standard deviation: actions are clipped to [-1, 1], more is all clipping
MAX_LAYER = 1_000_000  # units of one layer (the memory the networks need is checked before training)
MAX_BUFFER = 1_000_000_000  # replay buffer transitions (the memory it needs is checked before training)
# The top-level sections besides one per algorithm of the registry (pipeline.config.algorithms).
SECTIONS = ("seed", "collect", "pairs", "data_report", "encoders", "algo", "curricula", "training", "evaluate")


RECORD_VARIABLE = "GUIDED_LANDER_RECORD_PARAMS"
"""If set, a file to which every process appends each params key it reads, ``<stage>\t<key>`` a line
(``$GUIDED_LANDER_STAGE``, set by ``pipeline.stages.run_stage``): how a test checks that each stage
reads only the params ``dvc.yaml`` declares for it, so that a change to any other reruns nothing."""
STAGE_VARIABLE = "GUIDED_LANDER_STAGE"
_read_keys: set[str] | None = None  # the keys read so far, while recording


class _Recorded:
    """A params section that, while recording, notes each of its fields read, by its params key."""

    _DERIVED = frozenset({"algos", "generated", "away_starts"})  # containers of sections that carry their own keys

    def __getattribute__(self, name: str) -> Any:
        value = object.__getattribute__(self, name)
        if _read_keys is not None and not name.startswith("_") and not isinstance(value, _Recorded | _RecordedDict):
            prefix = object.__getattribute__(self, "__dict__").get("_key")
            if prefix is not None and name in type(self).__dataclass_fields__ and name not in _Recorded._DERIVED:
                _note_read(f"{prefix}.{name}" if prefix else name)
        return value


class _RecordedDict(dict):
    """A params mapping (``curricula``, ``evaluate.suites``) that, while recording, notes each entry
    whose value is read, as ``<key>.<name>``; its names alone (``in``, iteration) are not a read."""

    def _note(self, name: str) -> None:
        prefix = self.__dict__.get("_key")
        if _read_keys is not None and prefix is not None:
            _note_read(f"{prefix}.{name}")

    def __getitem__(self, name: str) -> Any:
        self._note(name)
        return super().__getitem__(name)

    def get(self, name: str, default: Any = None) -> Any:
        if name in self:
            self._note(name)
        return super().get(name, default)

    def items(self):
        for name in self:
            self._note(name)
        return super().items()

    def values(self):
        for name in self:
            self._note(name)
        return super().values()


def _note_read(key: str) -> None:
    if key not in _read_keys:
        _read_keys.add(key)
        with open(os.environ[RECORD_VARIABLE], "a", encoding="utf-8") as file:
            file.write(f"{os.environ.get(STAGE_VARIABLE, '')}\t{key}\n")


def _name_sections(params: Params) -> Params:
    """Give each section of ``params`` its key in the params document (for :class:`_Recorded`)."""
    named = {"": params, "evaluate.holdout": params.evaluate.holdout}
    named.update({name: getattr(params, name) for name in ("collect", "pairs", "data_report", "encoders")})
    named.update({"training": params.training, "evaluate": params.evaluate})
    named.update(params.algos)
    named.update({f"curricula.{name}.generate": section for name, section in params.generated.items()})
    for key, section in named.items():
        object.__setattr__(section, "_key", key)
    for section, name, key in ((params, "curricula", "curricula"), (params.evaluate, "suites", "evaluate.suites")):
        mapping = _RecordedDict(object.__getattribute__(section, name))
        mapping._key = key
        object.__setattr__(section, name, mapping)
    return params


def limits(
    low: float | None = None, high: float | None = None, *, choices: tuple[str, ...] | None = None, default=MISSING
):
    """A params field's allowed values, declared once beside it: a number in [``low``, ``high``] (an
    ``int`` field: an integer), or one of ``choices``. The reader checks every value against them."""
    metadata = {"low": low, "high": high, "choices": choices}
    return field(metadata=metadata) if default is MISSING else field(default=default, metadata=metadata)


@dataclass(frozen=True)
class CollectParams(_Recorded):
    episodes: int = limits(1, MAX_EPISODES)
    """Episodes the scripted pilot flies, cycling through ``routes``."""
    frames_per_region: int = limits(1, MAX_FRAMES_PER_REGION)
    """Frames kept per region (balanced sampling)."""
    frame_every: int = limits(1, 1000)
    """Only every n-th step of an episode is a candidate frame (neighbouring frames look alike)."""
    noise: float = limits(0.0, MAX_ACTION_NOISE)
    """Standard deviation of the pilot's action noise (diverse positions, tilts, flames)."""
    boundary_margin: float = limits(0.0, REGION_H / 2)  # more, and no point of a region is that far in
    """World units a frame's lander must be from every region border (clear labels, as a person
    labelling snapshots would choose; 0.3 units is 4.5 pixels of the 200 x 300 frame)."""
    routes: tuple[str, ...] = limits()
    """Instructions the pilot flies; together they must visit all 9 regions."""


@dataclass(frozen=True)
class PairsParams(_Recorded):
    languages: tuple[str, ...]
    per_language: int = limits(2, MAX_PAIRS)
    """Image-text pairs per language, half true and half false (the paper: 876)."""
    split: dict[str, float]
    """Share of frames in each of train, validation, test."""


@dataclass(frozen=True)
class DataReportParams(_Recorded):
    samples: int = limits(2, 1000)
    """Sample pairs shown in the picture, half true and half false."""


@dataclass(frozen=True)
class EncodersParams(_Recorded):
    embedding_dim: int = limits(1, 4096)
    downsample: int = limits(1, MAX_DOWNSAMPLE)
    """Area-pooling factor the CNN applies to the 200 x 300 frame first."""
    epochs: int = limits(1, MAX_EPOCHS)
    batch_size: int = limits(1, MAX_BATCH)
    learning_rate: float = limits(1e-12, 1.0)
    margin: float = limits(-1.0, 1.0)
    """``CosineEmbeddingLoss`` margin: false pairs are pushed below this cosine."""
    patience: int = limits(1, MAX_EPOCHS)
    """Stop after this many epochs without a better validation loss."""


ALGOS = tuple(ALGORITHMS)  # the registry's, in its order
CURRICULUM_KEYS = ("languages", "generate", "away_start")
SHAPING_FORMS = ("discounted", "undiscounted")  # pipeline.lander.shaping
READINGS = ("paper", "strict")  # pipeline.lander.reward: the two readings of the paper's progress term
DEFAULT_TRAINING_READING = "strict"  # params.yaml's; the paper reading is not yet measured as a training reward
DEFAULT_SHAPING_FORM = "undiscounted"  # params.yaml's: the discounted form learns here only with the pilot warm-up


@dataclass(frozen=True)
class AlgoParams(_Recorded):
    """One algorithm's section (``sac``, ``ppo``, ``ddpg``)."""

    steps: dict[str, int]
    """Env steps per curriculum."""
    n_envs: int
    net_arch: tuple[int, ...]
    hyperparameters: dict[str, Any]
    """Keyword arguments of the Stable-Baselines3 class, as given."""
    action_noise_sigma: float | None = None
    """Ornstein-Uhlenbeck action noise (DDPG, as in the paper); None: the algorithm's default."""
    backend: str = "sb3"
    """Which implementation trains it: ``sb3`` (Stable-Baselines3) or ``sbx`` (SBX, JAX)."""
    workers: int = 1
    """Processes that step the ``n_envs`` envs, each a share (``pipeline.training.workers``); 1: the learner's own."""
    per_curriculum: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Curriculum name -> hyperparameters it trains with instead of those of ``hyperparameters``
    (``sac.per_curriculum.telugu.batch_size``); curricula not named train with the shared ones."""

    def for_curriculum(self, curriculum: str) -> AlgoParams:
        """The settings curriculum ``curriculum`` trains with: its ``per_curriculum`` hyperparameters
        over the shared ones, and no ``per_curriculum`` left (what its training records)."""
        own = self.per_curriculum.get(curriculum, {})
        return replace(self, hyperparameters={**self.hyperparameters, **own}, per_curriculum={})


@dataclass(frozen=True)
class TrainingParams(_Recorded):
    eval_every: int = limits(1, MAX_STEPS)
    """Env steps between evaluations on the curriculum's paths."""
    eval_episodes: int = limits(1, MAX_EPISODES_PER_PATH)
    checkpoint_every: int = limits(1, MAX_STEPS)
    """Env steps between checkpoints (model and replay buffer) that an interrupted run resumes from."""
    shaping: float = limits(0.0, default=0.0)
    """Training reward only: the paper's plus this much per world unit of progress along the path
    (``pipeline.lander.shaping``); 0 trains on the paper's reward."""
    landing_shaping: float = limits(0.0, default=0.0)
    """Training reward only: once the pad is the target, this much per world unit of the final
    approach's distance from the pad's center line (``pipeline.lander.shaping``); 0: no such term."""
    touchdown_shaping: float = limits(0.0, default=0.0)
    """Training reward only: near the pad, once it is the target, this many units of Gymnasium's
    landing shaping (speed, tilt, legs on the pad; 10: its weights) and of a term that grows while
    the landing holds (``pipeline.lander.shaping``); 0: no such term."""
    step_penalty: float = limits(0.0, default=1.0)
    """Training reward only: each step the paper's reward pays -1 for (no progress, or off the path)
    pays ``-step_penalty`` instead (``pipeline.lander.shaping``); 1: the paper's."""
    off_path_penalty: float = limits(0.0, default=0.0)
    """Training reward only: this much more for each step in a region off the path (neither the last
    reached waypoint's nor the target's), on top of what the paper's reward pays (``pipeline.lander.shaping``)."""
    corner_shaping: float = limits(0.0, 1.0, default=0.0)
    """Training reward only: on a leg that changes row and column by one each, this share of the
    shaping's path left to fly goes through the corner the two regions share, the one way that stays
    on the path (``pipeline.lander.shaping``); 0: straight to the target."""
    reward_reading: str = limits(choices=READINGS, default=DEFAULT_TRAINING_READING)
    """Which reading of the paper's reward the training reward, and its shaping, build on
    (``pipeline.lander.reward.READINGS``): ``strict``, the one every default was tuned under, or ``paper``.
    Evaluation scores every flight under both, whatever this is."""
    shaping_form: str = limits(choices=SHAPING_FORMS, default=DEFAULT_SHAPING_FORM)
    """``discounted``: ``gamma * phi(s') - phi(s)``, phi = 0 at a terminal state (keeps the optimal
    policy); ``undiscounted``: ``phi(s') - phi(s)``, the earlier form (``pipeline.lander.shaping``)."""
    part_way: float = limits(0.0, 1.0, default=0.0)
    """Share of training episodes that start part way along their path, at a random waypoint
    between the first and the last, in its region (``pipeline.lander.env``); 0: all start at top center."""
    pilot_steps: int = limits(0, MAX_STEPS, default=0)
    """Off-policy algorithms (SAC, DDPG): the scripted pilot flies this many of the first env steps
    in place of the uniform random actions SB3 takes before ``learning_starts``; its transitions stay
    in the replay buffer (``pipeline.training.agents.piloted``). PPO: the pilot flies this many env steps
    before training, and the policy and value function are fitted to its flights (behaviour
    cloning, ``pipeline.training.agents.clone_pilot``; not counted in the steps). 0: no pilot."""
    pilot_noise: float = limits(0.0, 1.0, default=0.3)
    """Standard deviation of the noise added to the pilot's throttles during those steps."""


@dataclass(frozen=True)
class GenerateParams(_Recorded):
    """A curriculum's ``generate`` section: each training episode flies a freshly drawn route."""

    min_waypoints: int = limits(MIN_WAYPOINTS, MAX_WAYPOINTS)
    max_waypoints: int = limits(MIN_WAYPOINTS, MAX_WAYPOINTS)
    """Route length, the start and the landing included (``pipeline.grid.routes``: 3 to 8)."""
    bottom_sides_weight: float = limits(0.1, 10.0, default=1.0)
    """Weight of bottom left and bottom right, against 1 for any other region, at each step of the
    random walk that draws a route (``pipeline.grid.routes.random_route``); 1: uniform."""


@dataclass(frozen=True)
class HoldoutParams(_Recorded):
    paths: int = limits(1, MAX_HOLDOUT_PATHS)
    """Paths of the generated ``holdout`` suite (``pipeline.evaluation.evaluate.holdout_suite``)."""
    episodes: int = limits(1, MAX_EPISODES_PER_PATH)
    """Episodes flown per holdout path."""
    seed: int = limits(0, MAX_SEED)
    """The suite's own seed: its paths are the same whatever the pipeline's ``seed``."""


@dataclass(frozen=True)
class EvaluateParams(_Recorded):
    episodes: int = limits(1, MAX_EPISODES_PER_PATH)
    """Episodes flown per path, deterministic actions, seeds disjoint from training's."""
    suites: dict[str, tuple[str, ...]]
    """Curriculum -> the evaluation suites its agent flies besides ``seen`` (its training paths)."""
    ablation_episodes: int = limits(1, MAX_EPISODES_PER_PATH)
    """Episodes per path of each ablation of the agent (text or frame embedding taken away)."""
    holdout: HoldoutParams


@dataclass(frozen=True)
class Params(_Recorded):
    seed: int = limits(0, MAX_SEED)
    """Drives every random source: the same seed gives the same data bytes and the same metrics."""
    collect: CollectParams
    pairs: PairsParams
    data_report: DataReportParams
    encoders: EncodersParams
    algo: str
    curricula: dict[str, tuple[str, ...]]
    """Curriculum name -> the languages its training paths are written in."""
    generated: dict[str, GenerateParams]
    """Curriculum name -> its route generator, for the curricula that draw their training routes."""
    away_starts: dict[str, float]
    """Curriculum name -> ``curricula.<name>.away_start``: the share of its training episodes that
    start away from the path, in a region of the top or middle row, with a waypoint of the path as
    the first target (``pipeline.lander.env``); curricula without the key: 0."""
    algos: dict[str, AlgoParams]
    training: TrainingParams
    evaluate: EvaluateParams

    def curriculum(self, name: str) -> Curriculum:
        """Everything about curriculum ``name`` in one place (what every stage reads of it)."""
        if name not in self.curricula:
            raise ParamsError(f"{PARAMS_FILE}: no curriculum {name!r}; curricula: {', '.join(self.curricula)}")
        return Curriculum(name, self.curricula[name], self.generated.get(name), self.away_starts.get(name, 0.0), self)


@dataclass(frozen=True)
class Curriculum:
    """One curriculum: the languages its paths are written in, where its training routes come from
    (the paper's nine, or ``generate``: drawn afresh every episode), the share of its training
    episodes that start away from the path, and, read from their own sections when asked for (a
    stage records only the params it reads), its evaluation suites and its training steps."""

    name: str
    languages: tuple[str, ...]
    generate: GenerateParams | None
    """The route generator's settings (``curricula.<name>.generate``); None: the paper's training routes."""
    away_start: float
    _params: Params = field(repr=False, compare=False)

    @property
    def suites(self) -> tuple[str, ...]:
        """The evaluation suites its agent flies besides ``seen`` (``evaluate.suites.<name>``)."""
        return self._params.evaluate.suites[self.name]

    @property
    def steps(self) -> int:
        """Its training's env steps with the selected algorithm (``<algo>.steps.<name>``)."""
        return self._params.algos[self._params.algo].steps[self.name]


class _Section:
    """Reads one section of the params document, naming ``section.key`` in every error. Its keys
    are those given, or the fields of a params class."""

    def __init__(self, document: Mapping[str, Any], name: str, keys: tuple[str, ...] | type) -> None:
        if isinstance(keys, type):
            keys = tuple(f.name for f in fields(keys))
        self.name = name
        value = document.get(name)
        if not isinstance(value, Mapping):
            raise ParamsError(f"{PARAMS_FILE}: section '{name}' is missing or not a mapping (keys: {', '.join(keys)})")
        unknown = sorted(set(value) - set(keys))
        if unknown:
            raise ParamsError(f"{PARAMS_FILE}: unknown key(s) {unknown} in '{name}'; allowed: {', '.join(keys)}")
        self.values = value

    def get(self, key: str) -> Any:
        if key not in self.values:
            raise ParamsError(f"{PARAMS_FILE}: '{self.name}.{key}' is missing")
        return self.values[key]

    def integer(self, key: str, minimum: int = 0, maximum: int | None = None) -> int:
        value = self.get(key)
        too_big = maximum is not None and isinstance(value, int) and value > maximum
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum or too_big:
            allowed = f">= {minimum}" if maximum is None else f"in [{minimum}, {maximum}]"
            raise ParamsError(f"{PARAMS_FILE}: '{self.name}.{key}' must be an integer {allowed}, not {value!r}")
        return value

    def number(self, key: str, minimum: float = 0.0, maximum: float | None = None) -> float:
        value = self.get(key)
        number = not isinstance(value, bool) and isinstance(value, int | float) and math.isfinite(value)
        if not number or value < minimum or (maximum is not None and value > maximum):
            allowed = f">= {minimum}" if maximum is None else f"in [{minimum}, {maximum}]"
            raise ParamsError(f"{PARAMS_FILE}: '{self.name}.{key}' must be a number {allowed}, not {value!r}")
        return float(value)

    def choice(self, key: str, choices: tuple[str, ...]) -> str:
        value = self.get(key)
        if value not in choices:
            raise ParamsError(f"{PARAMS_FILE}: '{self.name}.{key}' is {value!r}; valid: {', '.join(choices)}")
        return value

    def read(self, cls: type, **given: Any):
        """An instance of the params class ``cls``: each field not ``given`` read from this section
        and checked against its declared :func:`limits` (a field with a default may be left out)."""
        values = dict(given)
        for spec in fields(cls):
            if spec.name in values:
                continue
            if spec.name not in self.values and spec.default is not MISSING:
                values[spec.name] = spec.default
                continue
            low, high, choices = (spec.metadata.get(k) for k in ("low", "high", "choices"))
            if choices is not None:
                values[spec.name] = self.choice(spec.name, choices)
            elif spec.type == "int":
                values[spec.name] = self.integer(spec.name, 0 if low is None else low, high)
            elif spec.type == "float":
                values[spec.name] = self.number(spec.name, 0.0 if low is None else low, high)
            elif spec.type == "tuple[str, ...]":
                values[spec.name] = self.strings(spec.name)
            else:
                raise TypeError(f"{cls.__name__}.{spec.name}: no reader for {spec.type}")
        return cls(**values)

    def strings(self, key: str) -> tuple[str, ...]:
        value = self.get(key)
        if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
            raise ParamsError(f"{PARAMS_FILE}: '{self.name}.{key}' must be a non-empty list of strings, not {value!r}")
        return tuple(value)


def parse_params(document: Mapping[str, Any]) -> Params:
    """Validate a params document (the content of ``params.yaml``)."""
    if not isinstance(document, Mapping):
        raise ParamsError(f"{PARAMS_FILE} must be a mapping of sections")
    sections = (*SECTIONS[:-1], *ALGORITHMS, SECTIONS[-1])
    unknown = sorted(str(name) for name in set(document) - set(sections))
    if unknown:
        raise ParamsError(f"{PARAMS_FILE}: unknown section(s) {unknown}; valid sections: {', '.join(sections)}")
    seed = document.get("seed")
    low, high = (next(f for f in fields(Params) if f.name == "seed").metadata[k] for k in ("low", "high"))
    if isinstance(seed, bool) or not isinstance(seed, int) or not low <= seed <= high:
        raise ParamsError(f"{PARAMS_FILE}: 'seed' must be an integer in [{low}, {high}], not {seed!r}")
    lexicon = default_lexicon()

    collect = _Section(document, "collect", CollectParams).read(CollectParams)
    for route in collect.routes:
        try:
            lexicon.parse(route)
        except InstructionError as error:
            raise ParamsError(f"{PARAMS_FILE}: 'collect.routes' has an invalid path: {error}") from None

    pairs = _Section(document, "pairs", PairsParams)
    languages = pairs.strings("languages")
    unknown = [code for code in languages if code not in lexicon.languages]
    if unknown or len(set(languages)) != len(languages):
        raise ParamsError(
            f"{PARAMS_FILE}: 'pairs.languages' must list distinct languages of {', '.join(lexicon.languages)}; "
            f"got {list(languages)}"
        )
    split = pairs.get("split")
    if not isinstance(split, Mapping) or set(split) != set(SPLITS):
        raise ParamsError(f"{PARAMS_FILE}: 'pairs.split' must give a share for each of {', '.join(SPLITS)}")
    split_section = _Section({"pairs.split": split}, "pairs.split", SPLITS)
    shares = {name: split_section.number(name) for name in SPLITS}
    if not math.isclose(sum(shares.values()), 1.0, abs_tol=1e-9) or min(shares.values()) <= 0:
        raise ParamsError(f"{PARAMS_FILE}: 'pairs.split' shares must be positive and sum to 1, not {shares}")

    per_language = pairs.read(PairsParams, languages=languages, split=shares).per_language
    if per_language % 2:
        raise ParamsError(
            f"{PARAMS_FILE}: 'pairs.per_language' must be even (half true, half false), not {per_language}"
        )

    algo = document.get("algo")
    if algo not in ALGORITHMS:  # the registry as it is now: a test registers one more
        raise ParamsError(f"{PARAMS_FILE}: 'algo' is {algo!r}; valid algorithms: {', '.join(ALGORITHMS)}")
    curricula_section = document.get("curricula")
    if not isinstance(curricula_section, Mapping) or not curricula_section:
        raise ParamsError(f"{PARAMS_FILE}: 'curricula' must map curriculum names to {{languages: [...]}}")
    curricula, generated, away_starts = {}, {}, {}
    for name in curricula_section:
        entry = _Section({f"curricula.{name}": curricula_section[name]}, f"curricula.{name}", CURRICULUM_KEYS)
        languages_of = entry.strings("languages")
        if "away_start" in entry.values:
            away_starts[str(name)] = entry.number("away_start", 0.0, 1.0)
        if "generate" in entry.values:
            key = f"curricula.{name}.generate"
            generate = _Section({key: entry.get("generate")}, key, GenerateParams).read(GenerateParams)
            if generate.max_waypoints < generate.min_waypoints:
                raise ParamsError(
                    f"{PARAMS_FILE}: '{key}.max_waypoints' must be at least min_waypoints "
                    f"({generate.min_waypoints}), not {generate.max_waypoints}"
                )
            generated[str(name)] = generate
        unknown = [code for code in languages_of if code not in lexicon.languages]
        if unknown:
            raise ParamsError(
                f"{PARAMS_FILE}: 'curricula.{name}.languages' has unknown {unknown}; "
                f"valid languages: {', '.join(lexicon.languages)}"
            )
        curricula[str(name)] = languages_of
    algos = {name: _algo_params(document, name, tuple(curricula)) for name in ALGORITHMS}
    training = _Section(document, "training", TrainingParams).read(TrainingParams)

    evaluate = _Section(document, "evaluate", EvaluateParams)
    holdout = _Section({"evaluate.holdout": evaluate.get("holdout")}, "evaluate.holdout", HoldoutParams)
    suites_section = _Section({"evaluate.suites": evaluate.get("suites")}, "evaluate.suites", tuple(curricula))
    suites = {}
    for name in curricula:
        listed = suites_section.values.get(name, [])
        if not isinstance(listed, list) or not all(s in suite_names() for s in listed):
            raise ParamsError(
                f"{PARAMS_FILE}: 'evaluate.suites.{name}' must list suites of {', '.join(suite_names())}, "
                f"not {listed!r} (the seen suite is always flown)"
            )
        for suite_name in listed:
            # The encoders learn the languages of pairs.languages only: a suite in another is noise to them.
            untaught = sorted(set(suite_languages(suite_name)) - set(languages))
            if untaught:
                raise ParamsError(
                    f"{PARAMS_FILE}: 'evaluate.suites.{name}' has {suite_name!r}, written in {untaught}, which "
                    f"'pairs.languages' ({', '.join(languages)}) does not teach the encoders; add them there"
                )
        suites[name] = tuple(listed)

    params = Params(
        seed=seed,
        collect=collect,
        pairs=PairsParams(languages=languages, per_language=per_language, split=shares),
        data_report=_Section(document, "data_report", DataReportParams).read(DataReportParams),
        encoders=_Section(document, "encoders", EncodersParams).read(EncodersParams),
        algo=algo,
        curricula=curricula,
        generated=generated,
        away_starts=away_starts,
        algos=algos,
        training=training,
        evaluate=evaluate.read(EvaluateParams, suites=suites, holdout=holdout.read(HoldoutParams)),
    )
    return _name_sections(params)


# --- Hyperparameters: each one the registry allows has a rule here (a test holds it) ---------------


@dataclass(frozen=True)
class Rule:
    """The values a hyperparameter may take: a number in a range, a whole number, a flag or one of
    some words, or null where ``nullable``. :meth:`refuses` returns what is wrong with a value."""

    kind: str  # "number", "integer", "flag", "word", "mapping" or "null" (only null: set by code, not params)
    low: float = 0.0
    high: float | None = None
    low_open: bool = False  # the lowest itself refused
    words: tuple[str, ...] = ()  # besides a number or integer (ent_coef: "auto"), or a word's choices
    pattern: str | None = None  # other words allowed, as a regular expression (ent_coef: "auto_0.1")
    also: tuple[int, ...] = ()  # integers allowed outside the range (gradient_steps: -1)
    nullable: bool = False

    def allowed(self) -> str:
        if self.kind == "null":
            return "null (a class is set by code, not params)"
        if self.kind == "flag":
            text = "true or false"
        elif self.kind == "mapping":
            text = "a mapping of keyword arguments"
        elif self.kind == "word":
            text = f"one of {', '.join(self.words)}"
        else:
            number = (lambda x: f"{int(x)}") if self.kind == "integer" else (lambda x: f"{x:g}")
            low = f"{'(' if self.low_open else '['}{number(self.low)}"
            high = "inf)" if self.high is None else f"{number(self.high)}]"
            text = f"{'an integer' if self.kind == 'integer' else 'a number'} in {low}, {high}"
            text += "".join(f" or {value}" for value in (*self.also, *map(repr, self.words)))
            text += f" or a word matching {self.pattern}" if self.pattern else ""
        return f"{text} or null" if self.nullable else text

    def refuses(self, value: Any) -> bool:
        if value is None:
            return not (self.nullable or self.kind == "null")
        if self.kind == "null":
            return True
        if self.kind == "flag":
            return not isinstance(value, bool)
        if self.kind == "mapping":
            return not (isinstance(value, Mapping) and all(isinstance(k, str) for k in value))
        if isinstance(value, str):
            return value not in self.words and not (self.pattern and re.fullmatch(self.pattern, value))
        if isinstance(value, bool) or self.kind == "word":
            return True
        if self.kind == "integer" and not isinstance(value, int):
            return True
        if not isinstance(value, int | float) or not math.isfinite(value):
            return True
        if value in self.also:
            return False
        low_ok = value > self.low if self.low_open else value >= self.low
        return not (low_ok and (self.high is None or value <= self.high))


def _integer(low: int, high: int, also: tuple[int, ...] = ()) -> Rule:
    return Rule("integer", low, high, also=also)


_UNIT = Rule("number", 0.0, 1.0, low_open=True)  # (0, 1]
_FLAG, _NO_CLASS, _KWARGS = Rule("flag"), Rule("null"), Rule("mapping", nullable=True)
HYPERPARAMETER_RULES: dict[str, Rule] = {
    "learning_rate": _UNIT,
    "qf_learning_rate": Rule("number", 0.0, 1.0, low_open=True, nullable=True),
    "gamma": _UNIT,
    "tau": _UNIT,
    "gae_lambda": Rule("number", 0.0, 1.0),
    "batch_size": _integer(1, MAX_BATCH),
    "buffer_size": _integer(1, MAX_BUFFER),
    "n_steps": _integer(1, MAX_STEPS),  # PPO's rollout per env; off-policy, the n-step return
    "n_epochs": _integer(1, MAX_EPOCHS),
    "learning_starts": _integer(0, MAX_STEPS),
    "train_freq": _integer(1, MAX_STEPS),  # env steps between updates (SB3's (n, "episode") form is code's)
    "gradient_steps": _integer(1, MAX_BATCH, also=(-1,)),  # -1: as many as env steps collected
    "target_update_interval": _integer(1, MAX_STEPS),
    "policy_delay": _integer(1, 1000),
    "sde_sample_freq": _integer(1, MAX_STEPS, also=(-1,)),  # -1: only at a rollout's start
    "stats_window_size": _integer(1, 1_000_000),
    "param_resets": _NO_CLASS,  # SBX's list of reset steps: not measured here
    "ent_coef": Rule("number", 0.0, 100.0, words=("auto",), pattern=r"auto_[0-9.e-]+"),  # SAC's; PPO's below
    "target_entropy": Rule("number", -1000.0, 1000.0, words=("auto",)),
    "clip_range": _UNIT,
    "clip_range_vf": Rule("number", 0.0, 1000.0, low_open=True, nullable=True),
    "target_kl": Rule("number", 0.0, 1000.0, low_open=True, nullable=True),
    "max_grad_norm": Rule("number", 0.0, 1e6, low_open=True),
    "vf_coef": Rule("number", 0.0, 1000.0),
    "use_sde": _FLAG,
    "use_sde_at_warmup": _FLAG,
    "normalize_advantage": _FLAG,
    "optimize_memory_usage": _FLAG,
    "device": Rule("word", words=("auto", "cpu", "cuda", "mps")),
    "tensorboard_log": _NO_CLASS,  # the training curves go to dvclive (reports/training)
    "replay_buffer_class": _NO_CLASS,
    "rollout_buffer_class": _NO_CLASS,
    "replay_buffer_kwargs": _KWARGS,
    "rollout_buffer_kwargs": _KWARGS,
}
# Where one algorithm's class reads a name otherwise: PPO's entropy coefficient is a number only.
ALGORITHM_RULES: dict[tuple[str, str], Rule] = {("ppo", "ent_coef"): Rule("number", 0.0, 100.0)}

# The hyperparameters each algorithm's class takes, in each backend: the registry's (pipeline.config.algorithms).
HYPERPARAMETERS: dict[tuple[str, str], frozenset[str]] = {
    (name, backend): spec.hyperparameters[backend] for name, spec in ALGORITHMS.items() for backend in BACKENDS
}


def _check_hyperparameters(hyperparameters: Any, key: str, name: str, backend: str) -> dict[str, Any]:
    """``hyperparameters`` (the value of params key ``key``) checked as keyword arguments of algorithm
    ``name``'s class in ``backend``: known names, each value of its :class:`Rule`'s type and range."""
    if not isinstance(hyperparameters, Mapping):
        raise ParamsError(f"{PARAMS_FILE}: '{key}' must be a mapping of keyword arguments")
    allowed = ALGORITHMS[name].hyperparameters[backend]
    unknown = sorted(set(hyperparameters) - allowed)
    if unknown:
        raise ParamsError(
            f"{PARAMS_FILE}: '{key}' has unknown {unknown}; allowed for {backend} {name}: {', '.join(sorted(allowed))}"
        )
    for hyperparameter, value in hyperparameters.items():
        rule = ALGORITHM_RULES.get((name, hyperparameter), HYPERPARAMETER_RULES[hyperparameter])
        if rule.refuses(value):
            raise ParamsError(f"{PARAMS_FILE}: '{key}.{hyperparameter}' must be {rule.allowed()}, not {value!r}")
    return dict(hyperparameters)


def _algo_params(document: Mapping[str, Any], name: str, curricula: tuple[str, ...]) -> AlgoParams:
    keys = (
        "steps",
        "n_envs",
        "net_arch",
        "hyperparameters",
        "per_curriculum",
        "action_noise_sigma",
        "backend",
        "per_backend",
        "workers",
    )
    section = _Section(document, name, keys)
    steps = _Section({f"{name}.steps": section.get("steps")}, f"{name}.steps", curricula)
    backend = section.values.get("backend", "sb3")
    if backend not in BACKENDS:
        raise ParamsError(f"{PARAMS_FILE}: '{name}.backend' is {backend!r}; valid backends: {', '.join(BACKENDS)}")
    hyperparameters = _check_hyperparameters(section.get("hyperparameters"), f"{name}.hyperparameters", name, backend)
    # Hyperparameters that only one backend's class takes (SBX's qf_learning_rate), used when it trains:
    # `-S ddpg.backend=sb3` then needs no other change.
    per_backend = section.values.get("per_backend") or {}
    if not isinstance(per_backend, Mapping) or set(per_backend) - set(BACKENDS):
        raise ParamsError(
            f"{PARAMS_FILE}: '{name}.per_backend' must map backends ({', '.join(BACKENDS)}) to hyperparameters, "
            f"not {per_backend!r}"
        )
    for other, values in per_backend.items():
        checked = _check_hyperparameters(values, f"{name}.per_backend.{other}", name, other)
        if other == backend:
            hyperparameters.update(checked)
    own = section.values.get("per_curriculum") or {}  # left out, or a key with nothing under it
    if not isinstance(own, Mapping) or set(own) - set(curricula):
        named = sorted(set(own) - set(curricula)) if isinstance(own, Mapping) else own
        raise ParamsError(
            f"{PARAMS_FILE}: '{name}.per_curriculum' must map curricula ({', '.join(curricula)}) to "
            f"hyperparameters, not {named!r}"
        )
    per_curriculum = {
        curriculum: _check_hyperparameters(value, f"{name}.per_curriculum.{curriculum}", name, backend)
        for curriculum, value in own.items()
    }
    net_arch = section.get("net_arch")
    if not isinstance(net_arch, list) or not all(not _integer(1, MAX_LAYER).refuses(n) for n in net_arch):
        raise ParamsError(
            f"{PARAMS_FILE}: '{name}.net_arch' must be a list of layer sizes, integers in [1, {MAX_LAYER}], "
            f"not {net_arch!r}"
        )
    sigma = section.values.get("action_noise_sigma")
    n_envs = section.integer("n_envs", 1, MAX_ENVS)
    workers = section.integer("workers", 1, n_envs) if "workers" in section.values else 1
    return AlgoParams(
        steps={c: steps.integer(c, 1, MAX_STEPS) for c in curricula},
        n_envs=n_envs,
        net_arch=tuple(net_arch),
        hyperparameters=hyperparameters,
        action_noise_sigma=None if sigma is None else section.number("action_noise_sigma", 0.0, MAX_ACTION_NOISE),
        backend=backend,
        workers=workers,
        per_curriculum=per_curriculum,
    )


def load_params(path: str | Path = PARAMS_FILE) -> Params:
    """Read and validate ``params.yaml``."""
    try:
        with open(path, encoding="utf-8") as f:
            document = yaml.safe_load(f)
    except FileNotFoundError:
        raise ParamsError(f"{path} not found: run the pipeline from the project's top folder") from None
    except yaml.YAMLError as error:
        raise ParamsError(f"{path} is not valid YAML: {error}") from None
    params = parse_params(document)
    if os.environ.get(RECORD_VARIABLE):
        global _read_keys
        _read_keys = set()
    return params
