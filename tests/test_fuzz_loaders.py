"""Fuzz tests of the recipe and pipeline loaders (hypothesis): mutations of the shipped
``datasets/*.toml`` and ``pipelines/*.toml`` (wrong types, missing and extra keys,
out-of-range, huge and non-finite numbers, unicode and empty strings, tables where scalars
belong) either load or raise a ValueError that names the file; never another exception."""

import copy
import datetime as dt
import math
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from phm.data.recipe import load_recipe, recipe_from_dict
from phm.pipeline import load_pipeline, pipeline_from_dict

ROOT = Path(__file__).resolve().parent.parent
RECIPES = sorted((ROOT / "datasets").glob("*.toml"))
PIPELINES = sorted((ROOT / "pipelines").glob("*.toml"))
FUZZ = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])

hostile_strings = st.sampled_from(["", " ", "\u00e9\u4e2d\U0001f600", "../../x", "/", ".", "a" * 300, "a/" * 3000,
                                  "a\x00b", "nan", "inf", "-1", "true"])
scalars = st.one_of(
    st.text(max_size=20), hostile_strings,
    st.integers(), st.sampled_from([0, -1, 1, 2**31, 2**63, 10**400, -(10**400)]),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -0.0]),
    st.booleans(), st.datetimes(), st.dates(), st.times(),
)
toml_values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                           st.dictionaries(st.text(max_size=8), inner, max_size=3)),
                           max_leaves=8)


def locations(value, here=()) -> list[tuple]:
    """The path (keys and indices) of every value inside a parsed TOML document."""
    found = []
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for k, v in items:
        found.append(here + (k,))
        found += locations(v, here + (k,))
    return found


def mutate(doc: dict, data) -> dict:
    """1-3 mutations: replace a value, delete it, add an unknown key, nudge a number or swap a string."""
    doc = copy.deepcopy(doc)
    for _ in range(data.draw(st.integers(1, 3), label="mutations")):
        places = locations(doc)
        if not places:
            break
        path = data.draw(st.sampled_from(places), label="where")
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        old = parent[path[-1]]
        action = data.draw(st.sampled_from(["replace", "delete", "add_key", "nudge", "restring"]), label="action")
        if action == "delete":
            del parent[path[-1]]
        elif action == "add_key" and isinstance(old, dict):
            old[data.draw(st.text(max_size=12), label="new key")] = data.draw(toml_values, label="new value")
        elif action == "nudge" and isinstance(old, (int, float)) and not isinstance(old, bool):
            parent[path[-1]] = data.draw(st.sampled_from([-old, old * 10**6, old + 1, old - 1, 0]))
        elif action == "restring" and isinstance(old, str):
            parent[path[-1]] = data.draw(st.one_of(hostile_strings, st.text(max_size=20)), label="new string")
        else:
            parent[path[-1]] = data.draw(toml_values, label="new value")
    return doc


def outcome(load, where: str) -> str:
    """'loaded' or 'named error'; any exception but a ValueError naming ``where`` fails the test."""
    try:
        load()
    except ValueError as exc:
        assert str(exc).startswith(f"{where}: "), f"a ValueError that does not name {where}: {exc}"
        return "named error"
    return "loaded"


@pytest.mark.parametrize("path", RECIPES, ids=lambda p: p.name)
def test_the_shipped_recipes_load(path):
    assert load_recipe(path).name


@pytest.mark.parametrize("path", PIPELINES, ids=lambda p: p.name)
def test_the_shipped_pipelines_load(path):
    assert load_pipeline(path).steps


@FUZZ
@given(base=st.sampled_from(RECIPES), data=st.data())
def test_mutated_recipes_load_or_raise_a_named_value_error(base, data):
    doc = mutate(tomllib.loads(base.read_text()), data)
    outcome(lambda: recipe_from_dict(doc, str(base)), str(base))


@FUZZ
@given(base=st.sampled_from(PIPELINES), data=st.data())
def test_mutated_pipelines_load_or_raise_a_named_value_error(base, data):
    doc = mutate(tomllib.loads(base.read_text()), data)
    outcome(lambda: pipeline_from_dict(doc, base), str(base))


@FUZZ
@given(text=st.one_of(st.binary(max_size=200), st.text(max_size=200).map(str.encode)))
def test_arbitrary_pipeline_file_bytes_raise_a_named_value_error(tmp_path_factory, text):
    f = tmp_path_factory.mktemp("fuzz") / "p.toml"
    f.write_bytes(text)
    outcome(lambda: load_pipeline(f), str(f))


def test_a_date_value_is_a_named_error_not_a_crash():
    """TOML dates parse to datetime objects: a wrong type like any other."""
    doc = tomllib.loads(PIPELINES[0].read_text())
    doc["step"][0]["recipe"] = dt.date(2024, 1, 1)
    with pytest.raises(ValueError, match=r"step 'dataset'.recipe: value datetime.date\(2024, 1, 1\) must be a "
                                         r"non-empty string"):
        pipeline_from_dict(doc, PIPELINES[0])


def test_a_huge_integer_where_a_number_belongs_is_a_named_error():
    """Found by the fuzzer: 10**400 made ``math.isfinite`` raise OverflowError."""
    doc = tomllib.loads((ROOT / "datasets" / "quickstart.toml").read_text())
    doc["recording"]["duration_s"] = 10**400
    with pytest.raises(ValueError, match=r"recipe: key 'recording.duration_s': value 1000+ must be finite"):
        recipe_from_dict(doc, "recipe")


def test_a_huge_integer_in_a_number_setting_is_a_named_error():
    """Found by the fuzzer: 10**400 made ``math.isfinite`` raise OverflowError in the schema."""
    doc = tomllib.loads((ROOT / "pipelines" / "quickstart.toml").read_text())
    doc["step"][2]["test_fraction"] = 10**400
    with pytest.raises(ValueError, match=r"step 'split'.test_fraction: value 1000+\.\.\. must be a finite number"):
        pipeline_from_dict(doc, ROOT / "pipelines" / "quickstart.toml")


@pytest.mark.parametrize("key", ["recipe", "output"])
def test_a_path_the_system_refuses_is_a_named_error(key):
    """Found by the fuzzer: a 300-character file name made ``Path.is_file`` raise OSError."""
    doc = tomllib.loads(PIPELINES[0].read_text())
    (doc["step"][0] if key == "recipe" else doc)[key] = "a" * 300
    where = "step 'dataset'.recipe" if key == "recipe" else "output"
    with pytest.raises(ValueError, match=rf"{PIPELINES[0]}: {where}: value 'a+\.\.\. is not a usable path "
                                         r"\(File name too long\)"):
        pipeline_from_dict(doc, PIPELINES[0])
