import unicodedata
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
import torch

from pipeline.config.params import parse_params
from pipeline.embedding.encoders import BimodalEncoder, CharVocabulary, EncoderConfig, checksum
from pipeline.grid.regions import REGIONS
from pipeline.lander.render import area_downsample
from pipeline.language.lexicon import default_lexicon
from pipeline.stages.embedding_report import best_threshold, embedding_metrics
from pipeline.stages.train_encoders import encoder_config, pair_data, train

LEXICON = default_lexicon()
ALL_TEXTS = LEXICON.every_phrase()


def random_frames(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, size=(n, 200, 300, 3), dtype=np.uint8)


@pytest.fixture(scope="module")
def model() -> BimodalEncoder:
    torch.manual_seed(0)
    return BimodalEncoder(EncoderConfig(), CharVocabulary.from_texts(ALL_TEXTS)).eval()


def test_shapes_and_dtypes(model):
    images = model.embed_frames(random_frames(3))
    texts = model.embed_texts(ALL_TEXTS[:5])
    assert images.shape == (3, 10) and images.dtype == np.float32
    assert texts.shape == (5, 10) and texts.dtype == np.float32


def test_batch_and_single_frame_embeddings_agree(model):
    frames = random_frames(4)
    batch = model.embed_frames(frames)
    single = np.concatenate([model.embed_frames(frames[i : i + 1]) for i in range(4)])
    np.testing.assert_allclose(batch, single, atol=1e-5)


@pytest.mark.parametrize("batch", [1, 4])
def test_downsampled_frames_embed_exactly_as_frames(model, batch):
    """What guided observations embed (frames drawn downsampled) gives the numbers of the frames,
    bit for bit, also from a view such as ``image[None]``: torch's kernel follows the strides (and
    the batch size, hence one batch size per comparison)."""
    frames = random_frames(batch)
    images = np.stack([area_downsample(frame, model.config.downsample) for frame in frames])
    expected = model.embed_frames(frames)
    assert np.array_equal(model.embed_downsampled(images), expected)
    assert np.array_equal(model.embed_downsampled(images[0][None]), model.embed_frames(frames[:1]))


def test_nfc_and_nfd_of_a_telugu_phrase_get_one_embedding(model):
    phrase = "పైన ఎడమ"  # "upper left"; ై (U+0C48) decomposes into U+0C46 U+0C56
    decomposed = unicodedata.normalize("NFD", phrase)
    assert decomposed != phrase
    np.testing.assert_array_equal(model.embed_texts([phrase]), model.embed_texts([decomposed]))


def test_unknown_characters_still_get_an_embedding(model):
    embedding = model.embed_texts(["මැද වම"])  # Sinhala: not in the vocabulary
    assert np.isfinite(embedding).all()
    assert not model.vocabulary.covers("මැද වම") and model.vocabulary.covers("Top  Center")


def test_save_and_load_give_identical_embeddings(model, tmp_path):
    model.save(tmp_path / "encoders")
    loaded = BimodalEncoder.load(tmp_path / "encoders")
    frames = random_frames(2)
    np.testing.assert_array_equal(model.embed_frames(frames), loaded.embed_frames(frames))
    np.testing.assert_array_equal(model.embed_texts(ALL_TEXTS), loaded.embed_texts(ALL_TEXTS))
    assert loaded.vocabulary.characters == model.vocabulary.characters
    assert len(checksum(tmp_path / "encoders")) == 64


def test_loading_a_missing_model_names_the_stage(tmp_path):
    with pytest.raises(FileNotFoundError, match="run `dvc repro train_encoders`"):
        BimodalEncoder.load(tmp_path)


def toy_pairs(n_frames: int = 18) -> tuple[pd.DataFrame, pd.DataFrame, np.ndarray]:
    """Frames whose brightness encodes their region, and true/false English pairs for them."""
    rng = np.random.default_rng(0)
    regions = [REGIONS[i % 9] for i in range(n_frames)]
    images = np.zeros((n_frames, 200, 300, 3), dtype=np.uint8)
    for i, region in enumerate(regions):
        row, column = divmod(REGIONS.index(region), 3)
        images[i, row * 66 : row * 66 + 66, column * 100 : column * 100 + 100] = 255
    frames = pd.DataFrame({"frame_id": range(n_frames), "region": regions})
    rows = []
    for i, region in enumerate(regions):
        other = REGIONS[(REGIONS.index(region) + 1 + int(rng.integers(8))) % 9]
        for text_region, label in ((region, 1), (other, -1)):
            split = ("train", "validation", "test")[i % 3] if i >= 9 else "train"
            rows.append(
                {
                    "frame_id": i,
                    "text": LEXICON.phrase(text_region, "en"),
                    "label": label,
                    "split": split,
                    "language": "en",
                    "frame_region": region,
                    "text_region": text_region,
                }
            )
    return pd.DataFrame(rows), frames, images


@pytest.fixture(scope="module")
def encoder_params(default_params_document):
    return parse_params(default_params_document).encoders


@pytest.fixture(scope="module")
def toy_training(encoder_params):
    """Encoders trained to convergence on toy frames (region = a white block), and the data."""
    pairs, frames, images = toy_pairs(27)
    params = replace(encoder_params, epochs=100, learning_rate=3e-3, batch_size=16, patience=1000)
    data = pair_data(pairs, frames, images, encoder_config(params))
    model, summary = train(data, params, seed=0)
    _, first_epoch = train(data, replace(params, epochs=1), seed=0)
    return pairs, frames, images, model, summary, first_epoch


def test_the_encoders_overfit_a_tiny_dataset(toy_training):
    *_, summary, first_epoch = toy_training
    assert summary["best_train_loss"] < first_epoch["best_train_loss"] / 5


def test_training_is_deterministic_for_a_seed(encoder_params):
    pairs, frames, images = toy_pairs()
    params = replace(encoder_params, epochs=3, batch_size=8)
    data = pair_data(pairs, frames, images, encoder_config(params))
    first, _ = train(data, params, seed=3)
    second, _ = train(data, params, seed=3)
    other, _ = train(data, params, seed=4)
    for (name, a), b, _ in zip(
        first.state_dict().items(), second.state_dict().values(), other.state_dict().values(), strict=True
    ):
        assert torch.equal(a, b), name
    assert any(
        not torch.equal(a, c) for a, c in zip(first.state_dict().values(), other.state_dict().values(), strict=True)
    )


def test_best_threshold_separates_separable_scores():
    scores = np.array([-0.9, -0.2, 0.1, 0.7, 0.95])
    labels = np.array([-1, -1, -1, 1, 1])
    threshold = best_threshold(scores, labels)
    assert 0.1 < threshold < 0.7


class OracleEncoder:
    """Stands in for a trained encoder: one-hot embeddings of the region a frame or text names.

    A frame's region index is written in its first pixel; ``merge`` maps regions onto others, to
    make an encoder that confuses them.
    """

    def __init__(self, merge: dict[str, str] | None = None, only_language: str | None = None) -> None:
        self.merge = merge or {}
        self.only_language = only_language  # merge the texts of this language alone (frames as they are)

    def _one_hot(self, regions) -> np.ndarray:
        return np.eye(9, dtype=np.float32)[[REGIONS.index(r) for r in regions]]

    def _merged(self, region: str) -> str:
        return self.merge.get(region, region)

    def embed_frames(self, frames: np.ndarray) -> np.ndarray:
        regions = [REGIONS[int(v)] for v in frames[:, 0, 0, 0]]
        return self._one_hot(regions if self.only_language else map(self._merged, regions))

    def embed_texts(self, texts) -> np.ndarray:
        waypoints = [LEXICON.waypoint(t) for t in texts]
        return self._one_hot(
            [self._merged(w.region) if self.only_language in (None, w.language) else w.region for w in waypoints]
        )


def oracle_dataset():
    pairs, frames, _ = toy_pairs(27)
    rows = []
    for language in ("en", "te"):  # the same pairs written in two languages
        rows.append(pairs.assign(language=language, text=[LEXICON.phrase(r, language) for r in pairs.text_region]))
    images = np.zeros((len(frames), 200, 300, 3), dtype=np.uint8)
    images[:, 0, 0, 0] = [REGIONS.index(r) for r in frames.region]
    return pd.concat(rows, ignore_index=True), frames, images


def test_metrics_of_a_perfect_encoder_are_perfect():
    pairs, frames, images = oracle_dataset()
    metrics = embedding_metrics(OracleEncoder(), pairs, frames, images)
    assert metrics["pair_accuracy"] == 1.0 and metrics["pair_roc_auc"] == 1.0
    assert metrics["pair_accuracy_by_language"] == {"en": 1.0, "te": 1.0} and metrics["pair_accuracy_min"] == 1.0
    assert metrics["retrieval_top1"] == {"en": 1.0, "te": 1.0}
    assert metrics["cross_language_agreement"] == 1.0


def test_metrics_see_an_encoder_that_confuses_top_and_bottom():
    pairs, frames, images = oracle_dataset()
    confused = OracleEncoder({"bottom left": "top left", "bottom center": "top center", "bottom right": "top right"})
    metrics = embedding_metrics(confused, pairs, frames, images)
    # Ties go to the first region listed (top), so bottom frames are retrieved wrong: 2 rows of 3 right.
    assert metrics["retrieval_top1"]["en"] == pytest.approx(2 / 3)
    assert metrics["cross_language_agreement"] == pytest.approx(1 - 3 / 9)


def test_pair_accuracy_per_language_shows_the_one_language_an_encoder_reads_wrong():
    pairs, frames, images = oracle_dataset()
    confused = OracleEncoder({"bottom left": "top left", "bottom right": "top right"}, only_language="te")
    metrics = embedding_metrics(confused, pairs, frames, images)
    by_language = metrics["pair_accuracy_by_language"]
    assert by_language["en"] == 1.0 and by_language["te"] < 1.0
    assert metrics["pair_accuracy_min"] == by_language["te"]
    assert metrics["pair_accuracy"] == pytest.approx((by_language["en"] + by_language["te"]) / 2)  # as many pairs each
    assert metrics["retrieval_top1"]["en"] == 1.0 and metrics["retrieval_top1"]["te"] < 1.0


def test_cross_language_agreement_is_undefined_for_one_language(toy_training):
    pairs, frames, images, model, *_ = toy_training
    assert embedding_metrics(model, pairs, frames, images)["cross_language_agreement"] is None
