"""formation_core.validation: the field checks every YAML input shares (scenarios, airframes,
controller gains, autopilot gains, identified aircraft)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from formation_core.errors import ScenarioError

from formation_core import validation as v


@pytest.mark.parametrize(
    ("value", "kwargs", "message"),
    [
        ("3", {}, "x.y: must be a number, got str '3'"),
        (True, {}, "x.y: must be a number, got bool True"),
        (math.nan, {}, "x.y: must be a number, got NaN"),
        (math.inf, {}, "x.y: must be finite, got inf"),
        (0.0, {"gt": 0.0}, "x.y: must be > 0, got 0"),
        (-1, {"ge": 0.0}, "x.y: must be >= 0, got -1"),
    ],
)
def test_number_names_the_field_and_the_reason(value, kwargs, message):
    with pytest.raises(ScenarioError) as info:
        v.number(value, "x.y", **kwargs)
    assert str(info.value) == message
    assert info.value.field == "x.y"


def test_number_integer_and_vector_convert():
    assert v.number(np.int64(3), "a") == 3.0 and isinstance(v.number(2, "a"), float)
    assert v.integer(7, "a", ge=0) == 7
    with pytest.raises(ScenarioError, match=r"^a: must be an integer, got float 1.5$"):
        v.integer(1.5, "a")
    np.testing.assert_array_equal(v.vector([1, 2.5], "p", 2), [1.0, 2.5])
    with pytest.raises(ScenarioError, match=r"^p\[1\]: must be a number"):
        v.vector([1, "b"], "p")
    with pytest.raises(ScenarioError, match=r"^p: must have 3 components, got 2$"):
        v.vector([1, 2], "p", 3)


def test_unknown_key_suggests_the_closest_allowed_name():
    with pytest.raises(ScenarioError) as info:
        v.check_keys({"duratoin": 1}, "", ("name", "duration"))
    assert info.value.field == "duratoin"
    assert "did you mean 'duration'?" in str(info.value) and "(allowed: name, duration)" in str(info.value)
    with pytest.raises(ScenarioError, match=r"^limits\.u_max: is required$"):
        v.check_keys({}, "limits", ("u_max",), required=("u_max",))
    assert v.suggest("zzz", ("name", "duration")) == ""


def test_in_source_appends_the_file_to_the_reason():
    exc = v.in_source(ScenarioError("airframe.mass", "must be > 0, got -1"), " (in a.yaml)")
    assert (exc.field, str(exc)) == ("airframe.mass", "airframe.mass: must be > 0, got -1 (in a.yaml)")


def test_read_yaml_rejects_duplicate_keys_and_reads_exponents_as_floats(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("a: 1e-3\nb: 2\n")
    assert v.read_yaml(str(path)) == {"a": 0.001, "b": 2}
    path.write_text("a: 1\na: 2\n")
    with pytest.raises(ScenarioError, match="duplicate key 'a'"):
        v.read_yaml(str(path))
    with pytest.raises(ScenarioError, match="cannot read airframe file"):
        v.read_yaml(str(tmp_path / "missing.yaml"), what="airframe file")
