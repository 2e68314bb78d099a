import unicodedata

import pytest

from pipeline.grid.regions import REGIONS
from pipeline.language.lexicon import InstructionError, Lexicon, default_lexicon, normalize, parse_instruction

LEXICON = default_lexicon()


@pytest.mark.parametrize("language", ["en", "te", "ta", "ml", "kn"])
def test_every_phrase_of_every_language_parses_to_its_region(language):
    for region in REGIONS:
        waypoint = LEXICON.waypoint(LEXICON.phrase(region, language))
        assert (waypoint.region, waypoint.language) == (region, language)


def test_mixed_language_instruction():
    path = parse_instruction("top center, మధ్య కేంద్రం, கீழ் மையம்")
    assert path.regions == ("top center", "middle center", "bottom center")
    assert path.languages == ("en", "te", "ta")
    assert path.instruction == "top center, మధ్య కేంద్రం, கீழ் மையம்"


def test_case_and_whitespace_are_normalized():
    path = parse_instruction("Top  Center ,middle center,bottom center")
    assert path.regions == ("top center", "middle center", "bottom center")
    assert path.waypoints[0].text == "top center"


def test_decomposed_unicode_parses_like_composed():
    # No phrase of Table 7 has a character with a canonical decomposition, so use one that does:
    # Tamil "ோ" (U+0BCB) decomposes to U+0BC6 U+0BBE.
    phrases = {r: f"கோ {r}" for r in REGIONS}
    lexicon = Lexicon({"languages": {"ta": {"name": "Tamil", "script": "Tamil", "phrases": phrases}}})
    composed = "கோ top center, கோ middle center, கோ bottom center"
    decomposed = unicodedata.normalize("NFD", composed)
    assert decomposed != composed
    assert lexicon.parse(decomposed) == lexicon.parse(composed)
    assert lexicon.parse(decomposed).waypoints[0].text == "கோ top center"


def test_old_style_malayalam_chillu_is_recognized():
    atomic = "മുകളിൽ മധ്യം"  # U+0D7D, chillu l
    old_style = atomic.replace("\u0d7d", "\u0d32\u0d4d\u200d")
    assert normalize(old_style) == normalize(atomic)
    assert LEXICON.waypoint(old_style).region == "top center"


@pytest.mark.parametrize("invisible", ["\u200c", "\u200d", "\u200b", "\u2060", "\ufeff"])
def test_invisible_format_characters_do_not_change_a_phrase(invisible):
    malayalam = LEXICON.phrase("middle left", "ml")
    typed = malayalam[:3] + invisible + malayalam[3:]
    assert typed != malayalam and normalize(typed) == malayalam
    assert LEXICON.waypoint(invisible + typed).region == "middle left"


def test_a_chillu_with_a_joiner_still_becomes_the_atomic_chillu():
    assert normalize("\u0d32\u0d4d\u200d") == "\u0d7d"


@pytest.mark.parametrize("value", [5, b"top center, bottom center", None, ["top center"]])
def test_an_instruction_that_is_not_text_names_its_type(value):
    with pytest.raises(TypeError, match=f"not {type(value).__name__}"):
        parse_instruction(value)


def test_a_phrase_in_a_script_the_lexicon_lacks_says_so():
    with pytest.raises(InstructionError, match="no phrases in Sinhala script") as error:
        parse_instruction("top center, මැද, bottom center")
    assert "Kannada (Kannada script)" in str(error.value) and "closest" not in str(error.value)


def test_kannada_parses_with_its_common_variants_read_as_the_lexicons_phrases():
    path = parse_instruction("ಮೇಲಿನ ಕೇಂದ್ರ, ಮಧ್ಯ ಎಡ, ಕೆಳಗಿನ ಕೇಂದ್ರ")
    assert path.regions == ("top center", "middle left", "bottom center") and set(path.languages) == {"kn"}
    variant = parse_instruction("ಮೇಲೆ ಕೇಂದ್ರ, ಮಧ್ಯ ಬಲ, ಕೆಳಗೆ ಕೇಂದ್ರ")
    assert variant.regions == ("top center", "middle right", "bottom center")
    # the text the encoders embed is the phrase they learned, not the variant typed
    assert [w.text for w in variant.waypoints] == ["ಮೇಲಿನ ಕೇಂದ್ರ", "ಮಧ್ಯ ಬಲ", "ಕೆಳಗಿನ ಕೇಂದ್ರ"]


def test_a_kannada_typo_names_the_closest_kannada_phrases():
    with pytest.raises(InstructionError, match="closest valid phrases") as error:
        parse_instruction("ಮೇಲಿನ ಕೆಂದ್ರ, ಮಧ್ಯ ಎಡ, ಕೆಳಗಿನ ಕೇಂದ್ರ")  # ಕೆ for ಕೇ
    assert "'ಮೇಲಿನ ಕೇಂದ್ರ' (kn: top center)" in str(error.value)


def test_a_variant_that_would_name_another_region_is_refused():
    phrases = {r: r for r in REGIONS}
    with pytest.raises(ValueError, match="names another region"):
        entry = {"name": "X", "script": "Latin", "phrases": phrases, "variants": {"top": ["bottom"]}}
        Lexicon({"languages": {"xx": entry}})


@pytest.mark.parametrize("separator", [";", " |", " ->"])
def test_another_separator_gets_a_hint_to_use_commas(separator):
    with pytest.raises(InstructionError, match="separate waypoints with commas"):
        parse_instruction(f"top center{separator} middle center, bottom center")


def test_unknown_phrase_names_the_closest_valid_phrases():
    with pytest.raises(InstructionError, match="unknown waypoint 'midle centre'") as error:
        parse_instruction("top center, midle centre, bottom center")
    assert "'middle center'" in str(error.value)


def test_unknown_phrase_in_another_script_suggests_that_script():
    with pytest.raises(InstructionError) as error:
        parse_instruction("top center, మధ్య కేంద్, bottom center")
    assert "మధ్య కేంద్రం" in str(error.value)


@pytest.mark.parametrize(
    ("instruction", "message"),
    [
        ("", "empty instruction"),
        ("   ", "empty instruction"),
        ("top center,, bottom center", "empty waypoint at position 2"),
        ("middle center, bottom center", "must start at 'top center'"),
        ("top center, middle center", "must end at 'bottom center'"),
        ("top center", "must end at 'bottom center'"),
        ("top center, top right, ఎగువ కుడి, bottom center", "waypoints 2 and 3 both name 'top right'"),
    ],
)
def test_each_bad_instruction_gets_its_own_message(instruction, message):
    with pytest.raises(InstructionError, match=message):
        parse_instruction(instruction)


def test_unknown_language_names_the_valid_ones():
    with pytest.raises(InstructionError, match="valid languages: en, te, ta, ml, kn"):
        LEXICON.make_path(["top center", "middle center", "bottom center"], "si")


def test_make_path_writes_one_language_per_waypoint():
    path = LEXICON.make_path(["top center", "top left", "middle left", "bottom center"], ["ml", "en", "ta", "te"])
    assert path.languages == ("ml", "en", "ta", "te")
    assert parse_instruction(path.instruction) == path


def test_a_new_language_is_a_data_change():
    document = {"languages": {"en": {"name": "English", "script": "Latin", "phrases": {r: r for r in REGIONS}}}}
    document["languages"]["xx"] = {"name": "Test", "script": "Latin", "phrases": {r: f"xx {r}" for r in REGIONS}}
    lexicon = Lexicon(document)
    path = lexicon.parse("xx top center, middle center, xx bottom center")
    assert path.languages == ("xx", "en", "xx")


def test_lexicon_with_a_missing_region_is_rejected():
    phrases = {r: r for r in REGIONS if r != "top left"}
    with pytest.raises(ValueError, match="missing regions \\['top left'\\]"):
        Lexicon({"languages": {"en": {"name": "English", "script": "Latin", "phrases": phrases}}})
