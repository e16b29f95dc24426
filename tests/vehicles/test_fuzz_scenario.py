"""Fuzzing the scenario loader with TOML documents: random ones built from dictionaries, and the
shipped paper scenario with one field replaced by a random value, removed, or given an extra
key, written out by a small TOML writer. The loader gives a Scenario or a ScenarioError whose
one-line message names the file and the field; never another exception."""

from __future__ import annotations

import copy
import datetime
import json
import math
import re
import tomllib

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vehicles.scenario import (Scenario, ScenarioError, load_scenario, parse_scenario,
                               resolve_scenario)

#: shapely says so when an obstacle's numbers are too large for its geometry (a circle of radius
#: 1e300); the loader refuses that obstacle all the same (outside the arena)
pytestmark = pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")

FUZZ = settings(max_examples=100, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

PAPER = tomllib.loads(resolve_scenario("paper").read_text(encoding="utf-8"))
SOURCE = "fuzz.toml"
#: the loader's field names, so that random documents reach past its first checks
_KEYS = ["name", "description", "world", "size", "origin", "lat", "lon", "alt", "obstacles",
         "type", "center", "radius", "points", "yaw", "goals", "position", "targets", "start",
         "speed", "dwell", "heading", "vehicles", "uav", "ugv", "kind", "altitude",
         "max_speed", "max_yaw_rate", "sensor", "range", "fov", "sigma", "rate", "p_detect",
         "false_alarm_rate", "mission", "ordered_goals", "goal_tolerance", "time_limit",
         "known_obstacles", "seed", "rectangle", "polygon", "circle", "quadrotor", "rover"]


# -- a small TOML writer ----------------------------------------------------------------------

def toml_key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else toml_value(key)


def toml_value(v) -> str:
    """``v`` as a TOML value: tables inline, arrays of anything (TOML 1.0), strings with quotes
    and backslashes escaped as JSON escapes them (which TOML reads the same; the strings drawn
    hold no control character, and no other escape, as TOML reads no escaped surrogate pair),
    floats as Python writes them."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, datetime.date):
        return v.isoformat()
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"no TOML for {type(v).__name__}")


def toml_document(doc: dict) -> str:
    return "\n".join(f"{toml_key(k)} = {toml_value(v)}" for k, v in doc.items()) + "\n"


def test_the_writer_writes_the_paper_scenario_back():
    text = toml_document(PAPER)
    assert tomllib.loads(text) == PAPER
    assert parse_scenario(text, SOURCE) == parse_scenario(
        resolve_scenario("paper").read_text(encoding="utf-8"), SOURCE)


# -- strategies -------------------------------------------------------------------------------

_text = st.text(st.characters(blacklist_categories=("Cs", "Cc")), max_size=8)
#: numbers where the loader's checks are thinnest: none, the extremes of a float, integers no
#: float holds (TOML integers have no bound in tomllib), the sizes of the paper's own fields
_edges = st.sampled_from([0, -1, 1, 2, 3, 4, -0.0, 5e-324, 1e-300, 1e308, -1e308, 2 ** 63,
                          -2 ** 63, 10 ** 400, -10 ** 400, 359.9, 360.0, 361.0, 90.0, 1.0, 0.5])
_scalars = (st.booleans() | st.integers() | st.floats() | _edges | _text |
            st.sampled_from(_KEYS) | st.dates())
_toml = st.recursive(_scalars, lambda kids: st.lists(kids, max_size=4) | st.dictionaries(
    st.sampled_from(_KEYS) | _text, kids, max_size=5), max_leaves=10)
_documents = st.dictionaries(st.sampled_from(_KEYS) | _text, _toml, max_size=8)


def _paths(obj, prefix=()):
    yield prefix
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _paths(v, prefix + (i,))


def field_of(path) -> str:
    """The loader's name of a place in the document: ``vehicles.uav.sensor.range``,
    ``obstacles[2].points[1][0]``."""
    out = ""
    for step in path:
        out += f"[{step}]" if isinstance(step, int) else (f".{step}" if out else step)
    return out


def root_of(field: str) -> str:
    """The top-level key a field's name begins with (quoted where it is not a bare key)."""
    if field.startswith('"'):
        return json.JSONDecoder().raw_decode(field)[0]
    return re.split(r"[.\[]", field)[0]


@st.composite
def mutations(draw):
    """(the paper scenario with one change, the path changed, what was done)."""
    doc = copy.deepcopy(PAPER)
    path = draw(st.sampled_from([p for p in _paths(doc) if p]))
    action = draw(st.sampled_from(["replace", "remove", "add"]))
    value = draw(_scalars | _toml)
    parent = doc
    for step in path[:-1]:
        parent = parent[step]
    last = path[-1]
    if action == "replace":
        parent[last] = value
    elif action == "remove":
        del parent[last]
    elif isinstance(parent[last], dict):
        parent[last][draw(st.sampled_from(_KEYS) | _text)] = value
    elif isinstance(parent[last], list):
        parent[last].append(value)
    else:
        parent[last] = [parent[last], value]
    return doc, path, action, value


def _kind(v) -> str:
    if isinstance(v, bool):
        return "boolean"
    if isinstance(v, (int, float)):
        return "number"
    return type(v).__name__


def _load(text: str, source: str = SOURCE) -> ScenarioError | None:
    """The loader's ScenarioError (checked: one line naming the file and a field), or None for
    a Scenario; any other exception fails the test."""
    try:
        scenario = parse_scenario(text, source)
    except ScenarioError as exc:
        message = str(exc)
        assert "\n" not in message and exc.source == source and exc.field and exc.expected
        assert message == f"{source}: {exc.field}: {exc.expected}"
        return exc
    assert isinstance(scenario, Scenario) and scenario.source == source
    assert scenario.goals and scenario.vehicles
    return None


# -- the properties ---------------------------------------------------------------------------

@FUZZ
@given(_documents)
def test_a_random_document_gives_a_scenario_or_a_scenario_error(doc):
    error = _load(toml_document(doc))
    if error is not None and doc:
        assert root_of(error.field) in set(doc) | {
            "name", "description", "world", "goals", "vehicles", "mission", "toml"}, error.field


@FUZZ
@given(data=st.data())
def test_a_document_with_random_sections_gives_a_scenario_or_a_scenario_error(data):
    doc = dict(PAPER)
    for key in data.draw(st.lists(st.sampled_from(sorted(PAPER)), min_size=1, max_size=3,
                                  unique=True)):
        doc[key] = data.draw(_toml)
    error = _load(toml_document(doc))
    if error is not None:
        assert root_of(error.field) in doc, error.field


@FUZZ
@given(mutations())
def test_a_changed_field_gives_a_scenario_or_an_error_naming_a_field(change):
    doc, path, action, value = change
    error = _load(toml_document(doc))
    where = field_of(path)
    old = PAPER
    for step in path:
        old = old[step]
    if action == "replace" and _kind(value) != _kind(old):
        # every field is typed: one of another type is refused, by its name or inside it
        assert error is not None and error.field.startswith(where), (where, value, error)
    elif action == "remove" and isinstance(path[-1], str) and error is not None:
        # a table's field removed: the loader says which is missing
        assert error.field == where and "missing" in error.expected, (where, error)


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz") / "mutated.toml"


@settings(FUZZ, max_examples=40)
@given(change=mutations())
def test_a_changed_file_is_refused_by_the_files_name(scenario_file, change):
    scenario_file.write_text(toml_document(change[0]), encoding="utf-8")
    try:
        load_scenario(scenario_file)
    except ScenarioError as exc:
        assert str(exc).startswith(f"{scenario_file}: {exc.field}: ") and "\n" not in str(exc)


# -- what the fuzzing found --------------------------------------------------------------------

@pytest.mark.parametrize("field,value", [
    (("mission", "time_limit"), 10 ** 400), (("world", "size", 0), -10 ** 400),
    (("vehicles", "uav", "sensor", "range"), 10 ** 400),
    (("obstacles", 3, "center", 1), 10 ** 400)], ids=["time_limit", "size", "range", "center"])
def test_an_integer_no_float_holds_is_refused_by_name(field, value):
    doc = copy.deepcopy(PAPER)
    parent = doc
    for step in field[:-1]:
        parent = parent[step]
    parent[field[-1]] = value
    error = _load(toml_document(doc))
    assert error is not None and error.field == field_of(field)
    assert error.expected == "a finite number"


def test_an_integer_tomllib_cannot_read_is_refused_as_toml():
    error = _load(toml_document(PAPER).replace("seed = 1", "seed = " + "1" * 5000))
    assert error is not None and error.field == "toml" and "valid TOML" in error.expected


def test_a_negative_seed_is_refused():
    doc = copy.deepcopy(PAPER)
    doc["mission"]["seed"] = -1
    error = _load(toml_document(doc))
    assert error is not None and error.field == "mission.seed" and ">= 0" in error.expected
    doc["mission"]["seed"] = 0
    assert _load(toml_document(doc)) is None


def test_a_key_that_is_no_bare_key_is_named_quoted_on_one_line():
    error = _load(toml_document({**PAPER, "": 1}))
    assert error is not None and error.field == '""' and "no such field" in error.expected
    error = _load(toml_document({**PAPER, "world": {**PAPER["world"], "a\nb": 1}}))
    assert error is not None and error.field == 'world."a\\nb"'


@pytest.mark.parametrize("name", ["", "a/b", "*", "uav ugv", "é"])
def test_a_vehicle_name_that_cannot_be_a_key_chunk_is_refused(name):
    doc = copy.deepcopy(PAPER)
    doc["vehicles"][name] = doc["vehicles"].pop("ugv")
    error = _load(toml_document(doc))
    assert error is not None and error.field == f"vehicles.{json.dumps(name)}"
    assert "vehicle name" in error.expected
