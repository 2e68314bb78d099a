"""The collect and pairs stages on tiny params, called as library functions."""

import os
import subprocess
import sys

import cv2
import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml
from conftest import ROOT

from pipeline.config.params import parse_params
from pipeline.core.outputs import FRAMES_INDEX
from pipeline.embedding.datasets import FRAMES_SCHEMA, PAIRS_SCHEMA, DatasetError, check_pairs, read_table, write_table
from pipeline.grid.regions import REGIONS, distance_to_border, region_of
from pipeline.stages.collect import collect
from pipeline.stages.pairs import build_pairs


@pytest.fixture(scope="module")
def tiny(tiny_params_document):
    return parse_params(tiny_params_document)


@pytest.fixture(scope="module")
def collected(tiny, tmp_path_factory):
    out = tmp_path_factory.mktemp("raw")
    return out, collect(tiny.collect, tiny.seed, out)


@pytest.fixture(scope="module")
def pair_table(tiny, collected):
    return build_pairs(collected[1], tiny.pairs, tiny.seed).to_pandas()


def test_frames_are_balanced_over_the_nine_regions(tiny, collected):
    _, frames = collected
    counts = frames.to_pandas().region.value_counts()
    assert set(counts.index) == set(REGIONS)
    assert (counts == tiny.collect.frames_per_region).all()


def test_frames_decode_to_200x300_rgb_and_match_their_label(collected):
    out, frames = collected
    table = frames.to_pandas()
    for row in table.itertuples():
        image = cv2.imread(str(out / row.file), cv2.IMREAD_UNCHANGED)
        assert image.shape == (200, 300, 3) and image.dtype == np.uint8
    assert all(region_of(r.x, r.y) == r.region for r in table.itertuples())


def test_frames_keep_clear_of_region_borders(tiny, collected):
    table = collected[1].to_pandas()
    assert all(distance_to_border(r.x, r.y) >= tiny.collect.boundary_margin for r in table.itertuples())


def test_the_same_seed_gives_byte_identical_files(tiny, collected, tmp_path):
    out, frames = collected
    again = tmp_path / "raw"
    collect(tiny.collect, tiny.seed, again)
    assert (again / FRAMES_INDEX.name).read_bytes() == (out / FRAMES_INDEX.name).read_bytes()
    for file in frames.column("file").to_pylist():
        assert (again / file).read_bytes() == (out / file).read_bytes()
    write_table(build_pairs(frames, tiny.pairs, tiny.seed), tmp_path / "a.parquet", PAIRS_SCHEMA)
    write_table(build_pairs(frames, tiny.pairs, tiny.seed), tmp_path / "b.parquet", PAIRS_SCHEMA)
    assert (tmp_path / "a.parquet").read_bytes() == (tmp_path / "b.parquet").read_bytes()


def test_another_seed_gives_other_frames(tiny, collected, tmp_path):
    _, frames = collected
    other = collect(tiny.collect, tiny.seed + 1, tmp_path / "raw")
    assert other.column("env_seed").to_pylist() != frames.column("env_seed").to_pylist()


def test_pair_counts_per_language_label_and_region(tiny, pair_table):
    per_language = tiny.pairs.per_language
    assert len(pair_table) == per_language * len(tiny.pairs.languages)
    for _, group in pair_table.groupby("language"):
        assert len(group) == per_language
        assert (group.label == 1).sum() == per_language // 2
        assert (group.label == -1).sum() == per_language - per_language // 2
        region_counts = group.frame_region.value_counts()
        assert set(region_counts.index) == set(REGIONS)
        assert region_counts.max() - region_counts.min() <= 1
        assert group.frame_id.is_unique  # a frame at most once per language
    assert pair_table.pair_id.tolist() == list(range(len(pair_table)))


def test_true_pairs_name_the_frame_region_and_false_ones_spread_over_the_others(pair_table):
    true, false = pair_table[pair_table.label == 1], pair_table[pair_table.label == -1]
    assert (true.text_region == true.frame_region).all()
    assert (false.text_region != false.frame_region).all()
    for _, group in false.groupby(["language", "frame_region"]):
        counts = group.text_region.value_counts()
        assert counts.max() <= 1 or counts.max() - counts.min() <= 1


def test_texts_are_the_lexicon_phrases(pair_table):
    from pipeline.language.lexicon import default_lexicon

    lexicon = default_lexicon()
    assert all(lexicon.phrase(r.text_region, r.language) == r.text for r in pair_table.itertuples())


def test_no_frame_is_in_two_splits_and_every_split_has_every_region(pair_table):
    assert (pair_table.groupby("frame_id").split.nunique() == 1).all()
    for split, group in pair_table.groupby("split"):
        assert set(group.frame_region) == set(REGIONS), split
        assert set(group.label) == {1, -1}


def test_too_few_frames_for_the_pairs_is_a_clear_error(tiny, collected):
    from dataclasses import replace

    with pytest.raises(DatasetError, match="raise collect.frames_per_region"):
        build_pairs(collected[1], replace(tiny.pairs, per_language=876), tiny.seed)


def test_missing_or_corrupt_or_wrong_table_names_the_stage_that_makes_it(tmp_path, collected):
    with pytest.raises(DatasetError, match="does not exist; it is made by the 'collect' stage"):
        read_table(tmp_path / "frames.parquet", FRAMES_SCHEMA, made_by="collect")
    corrupt = tmp_path / "pairs.parquet"
    corrupt.write_bytes(b"PAR1 this is not parquet")
    with pytest.raises(DatasetError, match="not a readable Parquet file.*run `dvc repro pairs`"):
        read_table(corrupt, PAIRS_SCHEMA, made_by="pairs")
    pq.write_table(collected[1], corrupt)  # a frames table where pairs are expected
    with pytest.raises(DatasetError, match="expected \\[pair_id: int32"):
        read_table(corrupt, PAIRS_SCHEMA, made_by="pairs")


def test_tables_round_trip_with_their_schema(tmp_path, collected):
    write_table(collected[1], tmp_path / "frames.parquet", FRAMES_SCHEMA)
    assert read_table(tmp_path / "frames.parquet", FRAMES_SCHEMA, made_by="collect").equals(collected[1])


def test_a_pair_table_the_pairs_stage_did_not_write_is_refused(collected, pair_table):
    frames = collected[1].to_pandas()
    assert check_pairs(pair_table, frames) is pair_table
    bad = pair_table.copy()
    bad.loc[0, "split"] = "holdout"
    bad.loc[1, "label"] = 0
    bad.loc[2, "frame_id"] = 10**9
    with pytest.raises(DatasetError) as error:
        check_pairs(bad, frames)
    message = str(error.value)
    assert "unknown split values ['holdout']" in message and "labels [0]" in message
    assert "1 frame ids not in the frames table (1000000000)" in message and "dvc repro pairs" in message


@pytest.mark.parametrize(
    ("stage", "args", "message"),
    [
        ("train_agent", ["nosuch"], "train_agent: error: usage: train_agent [<curriculum>]"),
        ("evaluate", [], "evaluate: error: usage: evaluate <curriculum>"),
    ],
)
def test_a_stage_ends_a_users_mistake_with_one_line_and_status_2(stage, args, message):
    result = subprocess.run(
        [sys.executable, "-m", f"pipeline.stages.{stage}", *args], capture_output=True, text=True, cwd=ROOT
    )
    assert result.returncode == 2
    assert result.stderr.strip().startswith(message) and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_a_refused_training_setting_deletes_nothing(tmp_path, default_params_document):
    """PPO's pilot cloning needs the sb3 backend: the stage says so before it clears the old agent."""
    params = {**default_params_document, "algo": "ppo"}
    params["ppo"] = {**params["ppo"], "backend": "sbx"}
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    previous = tmp_path / "models" / "agents" / "telugu" / "agent.json"
    previous.parent.mkdir(parents=True)
    previous.write_text("{}")
    result = subprocess.run(
        [sys.executable, "-m", "pipeline.stages.train_agent", "telugu"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "cloning the pilot into ppo needs 'ppo.backend' sb3, not 'sbx'" in result.stderr
    assert previous.read_text() == "{}"
