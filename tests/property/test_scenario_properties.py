"""Property-based tests of scenario loading (docs/reliability.md, "Bad input").

Every example starts from a shipped scenario (``scenarios/phase3.yaml``: random start box,
normal velocities, explicit keyframes; ``scenarios/contrast.yaml``: explicit positions and
velocities, a preset maneuver) and changes it: a field set to NaN, +-inf, a huge, tiny or
negative number, a wrong type, or deleted; a list emptied, shortened or given a duplicate; an
agent id out of range; leaders or the whole formation made collinear; edges removed; an
obstacle put over an agent's start. The result goes through the real entry point,
:func:`formation_core.scenario.load_scenario` (on the mapping and on a YAML file), followed by
the check every caller runs, :func:`formation_core.affine.check_formation`.

Property: the scenario either loads with finite, validated values (re-checked here
independently of the loader: shapes, ranges, obstacle clearance at t = 0, a finite maneuver),
or loading raises :class:`ScenarioError` whose field path names the changed field, or the
check raises :class:`InfeasibleFormation` with a documented condition. Any other exception
(KeyError, TypeError, OverflowError, numpy's LinAlgError ...) fails the test.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import re
import sys
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from formation_core.affine import check_formation
from formation_core.errors import InfeasibleFormation, ScenarioError
from formation_core.maneuver import Maneuver
from formation_core.obstacles import Circle, Polygon, Rectangle
from formation_core.scenario import MAX_STEPS, Scenario, load_scenario
from hypothesis import assume, given, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"
BASE_NAMES = ("phase3", "contrast")
CONDITIONS = {"lemma1", "lemma2", "lemma3", "input"}

Key = str | int
TreePath = tuple[Key, ...]


def _read(name: str) -> dict[str, Any]:
    """A shipped scenario as the mapping its YAML file holds."""
    return yaml.safe_load((SCENARIOS / f"{name}.yaml").read_text(encoding="utf-8"))


BASES: dict[str, dict[str, Any]] = {name: _read(name) for name in BASE_NAMES}
LOADED: dict[str, Scenario] = {name: load_scenario(SCENARIOS / f"{name}.yaml") for name in BASE_NAMES}
_TMP = Path(tempfile.mkdtemp(prefix="scenario-properties-"))


# =========================================================================== tree paths


def dotted(path: TreePath) -> str:
    """``("formation", "edges", 3, 0)`` -> ``"formation.edges[3][0]"`` (the loader's field syntax)."""
    out = ""
    for key in path:
        out += f"[{key}]" if isinstance(key, int) else (f".{key}" if out else str(key))
    return out


def walk(tree: Any, prefix: TreePath = ()) -> Iterator[tuple[TreePath, Any]]:
    """Every node below ``tree`` (mappings and lists), depth first, with its path."""
    items = tree.items() if isinstance(tree, dict) else enumerate(tree) if isinstance(tree, list) else ()
    for key, value in items:
        yield (*prefix, key), value
        yield from walk(value, (*prefix, key))


def parent_of(tree: Any, path: TreePath) -> Any:
    node = tree
    for key in path[:-1]:
        node = node[key]
    return node


NODES: dict[str, list[TreePath]] = {name: [p for p, _ in walk(base)] for name, base in BASES.items()}
LISTS: dict[str, list[TreePath]] = {
    name: [p for p, v in walk(base) if isinstance(v, list) and v] for name, base in BASES.items()
}
MAP_KEYS: dict[str, list[TreePath]] = {
    name: [p for p in paths if isinstance(p[-1], str)] for name, paths in NODES.items()
}
NUMBERS: dict[str, list[TreePath]] = {
    name: [p for p, v in walk(base) if isinstance(v, (int, float)) and not isinstance(v, bool)]
    for name, base in BASES.items()
}
ID_PATHS: dict[str, list[TreePath]] = {
    name: [p for p in NUMBERS[name] if p[:2] in (("formation", "edges"), ("formation", "leaders"))]
    for name in BASE_NAMES
}


# =========================================================================== mutations


@dataclass(frozen=True)
class Mutation:
    """One change of a scenario mapping: ``kind`` at ``path`` (with ``value`` where it needs one)."""

    kind: str  # set | scale | delete | empty | duplicate | drop
    path: TreePath
    value: Any = None

    def apply(self, data: dict[str, Any]) -> None:
        """Apply in place; a path that an earlier mutation removed is skipped."""
        try:
            parent = parent_of(data, self.path)
            key = self.path[-1]
            current = parent[key]
        except (KeyError, IndexError, TypeError):
            return
        if self.kind == "set":
            parent[key] = copy.deepcopy(self.value)
        elif self.kind == "scale" and isinstance(current, (int, float)) and not isinstance(current, bool):
            parent[key] = current * self.value
        elif self.kind == "delete":
            del parent[key]
        elif self.kind == "empty" and isinstance(current, (list, dict)):
            parent[key] = type(current)()
        elif self.kind == "duplicate" and isinstance(current, list) and current:
            current.append(copy.deepcopy(current[self.value % len(current)]))
        elif self.kind == "drop" and isinstance(current, list) and current:
            del current[self.value % len(current)]


#: Values no scenario field should take silently (plus the random floats and integers below).
HOSTILE = [
    math.nan,
    math.inf,
    -math.inf,
    1e308,
    -1e308,
    sys.float_info.max,
    5e-324,
    0.0,
    -0.0,
    -1.0,
    10**400,  # an integer no float can hold
    -(10**400),
    2**64,
    True,
    None,
    "",
    "nan",
    "1",
    [],
    {},
    [math.nan, math.inf],
    {"x": 1},
]
HOSTILE_VALUES = st.one_of(
    st.sampled_from(HOSTILE),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2**70), max_value=2**70),
)
SCALES = st.sampled_from([1e300, -1e300, 1e12, -1.0, 0.0, 1e-300, 1e-12])
BAD_IDS = st.one_of(st.sampled_from([0, -1, 8, 10**20, 1.5, "1", True, None]), st.integers(-(2**40), 2**40))


def paths_in(paths: list[TreePath]) -> st.SearchStrategy[TreePath]:
    """One of ``paths``, each top-level section equally likely (``dt`` as often as one of the 40
    numbers of ``maneuver``), then uniform within the section."""
    sections: dict[Key, list[TreePath]] = {}
    for path in paths:
        sections.setdefault(path[0], []).append(path)
    return st.sampled_from(sorted(sections, key=str)).flatmap(lambda key: st.sampled_from(sections[key]))


def mutation_strategy(name: str) -> st.SearchStrategy[Mutation]:
    """Any one mutation of base scenario ``name``."""
    index = st.integers(min_value=0, max_value=63)
    return st.one_of(
        st.builds(Mutation, st.just("set"), paths_in(NODES[name]), HOSTILE_VALUES),
        st.builds(Mutation, st.just("scale"), paths_in(NUMBERS[name]), SCALES),
        st.builds(Mutation, st.just("set"), st.sampled_from(ID_PATHS[name]), BAD_IDS),
        st.builds(Mutation, st.just("delete"), paths_in(MAP_KEYS[name])),
        st.builds(Mutation, st.just("empty"), paths_in(LISTS[name])),
        st.builds(Mutation, st.just("duplicate"), paths_in(LISTS[name]), index),
        st.builds(Mutation, st.just("drop"), paths_in(LISTS[name]), index),
    )


@st.composite
def mutated_scenarios(draw: st.DrawFn) -> tuple[dict[str, Any], list[Mutation]]:
    """A base scenario with one to three mutations applied, and the mutations."""
    name = draw(st.sampled_from(BASE_NAMES))
    mutations = draw(st.lists(mutation_strategy(name), min_size=1, max_size=3))
    data = copy.deepcopy(BASES[name])
    for mutation in mutations:
        mutation.apply(data)
    return data, mutations


# =========================================================================== the property


def check_loaded(s: Scenario) -> None:
    """Independent checks of a scenario that loaded: every value finite and within the schema."""
    scalars = (s.dt, s.duration, s.v_min, s.v_max, s.u_max, s.agent_radius, s.tracking_tolerance)
    assert all(math.isfinite(x) and x > 0.0 for x in scalars), scalars
    assert s.v_min <= s.v_max
    assert 1 <= s.steps <= MAX_STEPS and math.isclose(s.steps * s.dt, s.duration, rel_tol=1e-6)
    n, d = s.nominal.shape
    assert d in (2, 3) and n >= d + 1
    for arr in (s.nominal, s.p0, s.v0):
        assert arr.shape == (n, d) and np.all(np.isfinite(arr)), arr
    assert len({tuple(row) for row in s.nominal.tolist()}) == n, "coincident nominal rows"
    assert s.edges and all(0 <= i < j < n for i, j in s.edges) and len(set(s.edges)) == len(s.edges)
    assert len(set(s.leaders)) == len(s.leaders) >= d + 1 and all(0 <= i < n for i in s.leaders)
    assert all(math.isfinite(v) and v >= 0.0 for v in s.gains.as_dict().values())
    _check_clear_at_start(s)
    _check_maneuver(s)


def _check_clear_at_start(s: Scenario) -> None:
    """No agent within agent_radius of an obstacle active at t = 0; agents >= 2 radii apart."""
    for obstacle in s.obstacles:
        if obstacle.active(0.0):
            gap = np.asarray(obstacle.signed_distance(s.p0))
            assert np.all(gap >= s.agent_radius), f"agent inside obstacle {obstacle.id!r} at t = 0: {gap.tolist()}"
    diff = s.p0[:, None, :] - s.p0[None, :, :]
    dist = np.linalg.norm(diff, axis=2) + np.diag(np.full(s.num_agents, np.inf))
    assert dist.min() >= 2.0 * s.agent_radius


def _check_maneuver(s: Scenario) -> None:
    """The planned maneuver (A, b and their derivatives) is finite over the flight and at every keyframe."""
    maneuver = Maneuver(s.keyframes)
    times = np.concatenate([np.linspace(0.0, s.duration, 33), [kf.t for kf in s.keyframes]])
    sample = maneuver.evaluate_many(times)
    for name in ("A", "b", "dA", "db", "ddA", "ddb"):
        values = getattr(sample, name)
        assert np.all(np.isfinite(values)), f"maneuver {name} not finite: {values}"


def names_field(err: ScenarioError, path: TreePath) -> bool:
    """Whether ``err`` points at ``path``: its field is ``path``, inside it or around it, in the same
    section, or its message names the field's key (cross-field rules such as v_min <= v_max)."""
    field, target = err.field, dotted(path)
    if field == target or field.startswith((f"{target}.", f"{target}[")) or target.startswith(field):
        return True
    if re.split(r"[.\[ ]", field, maxsplit=1)[0] == re.split(r"[.\[]", target, maxsplit=1)[0]:
        return True
    names = [key for key in path if isinstance(key, str)]
    return bool(names) and re.search(rf"\b{re.escape(names[-1])}\b", str(err)) is not None


def check_error(err: ScenarioError, mutations: list[Mutation]) -> None:
    """A clear error: ``"<field>: <reason>"`` naming one of the mutated fields."""
    assert isinstance(err.field, str) and err.field, repr(err)
    assert str(err).startswith(f"{err.field}: ") and len(str(err)) > len(err.field) + 2, str(err)
    paths = [dotted(m.path) for m in mutations]
    assert any(names_field(err, m.path) for m in mutations), f"{err} does not name any of {paths}"


def outcome(load: Callable[[], Scenario]) -> tuple[str, Any]:
    """Run ``load`` and the formation check: ("ok", scenario) | ("scenario", error) | ("infeasible", error).

    Any other exception propagates and fails the test with its traceback.
    """
    try:
        s = load()
    except ScenarioError as err:
        return "scenario", err
    check_loaded(s)
    try:
        check_formation(s.nominal, s.edges, s.leaders)
    except InfeasibleFormation as err:
        assert err.condition in CONDITIONS, err
        assert str(err).startswith(f"{err.condition}: "), str(err)
        return "infeasible", err
    return "ok", s


def write_yaml(data: Any, name: str = "mutated.yaml") -> Path:
    path = _TMP / name
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


# =========================================================================== tests: random mutations


@given(mutated_scenarios())
def test_mutated_scenario_loads_validated_or_names_the_field(case: tuple[dict[str, Any], list[Mutation]]) -> None:
    data, mutations = case
    kind, result = outcome(lambda: load_scenario(data))
    if kind == "scenario":
        check_error(result, mutations)


@settings(max_examples=max(10, settings.default.max_examples // 2))
@given(mutated_scenarios())
def test_yaml_file_gives_the_same_outcome_as_the_mapping(case: tuple[dict[str, Any], list[Mutation]]) -> None:
    """The file route (YAML 1.2 floats, .nan/.inf, big integers) must agree with the mapping route."""
    data, _ = case
    by_mapping = outcome(lambda: load_scenario(data))
    by_file = outcome(lambda: load_scenario(write_yaml(data)))
    assert by_file[0] == by_mapping[0], (by_mapping, by_file)
    if by_file[0] == "ok":
        for name in ("nominal", "p0", "v0"):
            np.testing.assert_array_equal(getattr(by_file[1], name), getattr(by_mapping[1], name))
    else:
        assert str(by_file[1]) == str(by_mapping[1])


YAML_NOISE = st.text(alphabet="{}[]:,-#&*!|>'\"%@`\t\n .0123456789eE+naif", min_size=1, max_size=12)


@st.composite
def corrupted_texts(draw: st.DrawFn) -> str:
    """scenarios/phase3.yaml with a span deleted, noise inserted, a line repeated, or cut short."""
    text = (SCENARIOS / "phase3.yaml").read_text(encoding="utf-8")
    for _ in range(draw(st.integers(1, 3))):
        at = draw(st.integers(0, len(text)))
        op = draw(st.sampled_from(["delete", "insert", "repeat_line", "cut"]))
        if op == "delete":
            text = text[:at] + text[at + draw(st.integers(1, 40)) :]
        elif op == "insert":
            text = text[:at] + draw(YAML_NOISE) + text[at:]
        elif op == "repeat_line":
            lines = text.splitlines(keepends=True) or [""]
            k = at % len(lines)
            text = "".join([*lines[: k + 1], lines[k], *lines[k + 1 :]])
        else:
            text = text[:at]
    return text


@given(corrupted_texts())
def test_corrupted_yaml_text_loads_validated_or_fails_clearly(text: str) -> None:
    path = _TMP / "corrupted.yaml"
    path.write_text(text, encoding="utf-8")
    kind, result = outcome(lambda: load_scenario(path))
    if kind == "scenario":
        assert result.field and str(result).startswith(f"{result.field}: "), str(result)
        assert len(str(result)) > len(result.field) + 2


# =========================================================================== tests: deterministic sweeps
#
# The random mutations above explore combinations; these sweeps make sure that, in every run,
# each kind of numeric field meets each extreme value at least once (CI examples are few).

EXTREMES = [math.nan, math.inf, -math.inf, sys.float_info.max, -sys.float_info.max, 5e-324, -1.0, 10**400]


def representatives(paths: list[TreePath]) -> list[TreePath]:
    """The first and last path of each pattern (indices replaced by ``*``): one per kind of field."""
    groups: dict[str, list[TreePath]] = {}
    for path in paths:
        groups.setdefault(re.sub(r"\[\d+\]", "[*]", dotted(path)), []).append(path)
    return sorted({p for group in groups.values() for p in (group[0], group[-1])}, key=dotted)


SWEEP = [(name, path) for name in BASE_NAMES for path in representatives(NUMBERS[name])]


@pytest.mark.parametrize(("name", "path"), SWEEP, ids=[f"{n}:{dotted(p)}" for n, p in SWEEP])
def test_every_numeric_field_at_the_float_limits(name: str, path: TreePath) -> None:
    for value in EXTREMES:
        data = copy.deepcopy(BASES[name])
        mutation = Mutation("set", path, value)
        mutation.apply(data)
        kind, result = outcome(lambda data=data: load_scenario(data))
        if kind == "scenario":
            check_error(result, [mutation])


@pytest.mark.parametrize("big", [sys.float_info.max, 1e308])
def test_spans_that_overflow_are_refused(big: float) -> None:
    """A start box or a heading range from -big to +big: max - min overflows to inf."""
    data = copy.deepcopy(BASES["phase3"])
    data["initial"]["positions"]["random_box"].update({"min": [-big, -30.0], "max": [big, 30.0]})
    kind, result = outcome(lambda: load_scenario(data))
    assert kind == "scenario" and result.field.startswith("initial.positions.random_box"), (kind, result)
    data = copy.deepcopy(BASES["phase3"])
    data["initial"]["velocities"] = {"speed": 40.0, "heading_range": [-big, big], "seed": 1}
    kind, result = outcome(lambda: load_scenario(data))
    assert kind == "scenario" and result.field == "initial.velocities.heading_range", (kind, result)


def _phase3_text(**replace: str) -> str:
    text = (SCENARIOS / "phase3.yaml").read_text(encoding="utf-8")
    for old, new in replace.items():
        assert old in text
        text = text.replace(old, new)
    return text


def _alias_bomb(levels: int = 9) -> str:
    """A ``controller`` block whose level k lists level k - 1 eight times: 8**9 leaves in 700 bytes of YAML.

    Walked naively (once per reference) it would take minutes; the loader must visit each list once.
    """
    lines = ["controller:", "  b0: &b0 [1, 1, 1, 1, 1, 1, 1, 1]"]
    lines += [f"  b{k}: &b{k} [{', '.join([f'*b{k - 1}'] * 8)}]" for k in range(1, levels)]
    return "\n".join(lines) + "\n"


YAML_EDGE_CASES = {
    "nested_too_deep": _phase3_text() + "\nextra: " + "[" * 1000 + "]" * 1000 + "\n",
    "top_level_nested_too_deep": "[" * 1000 + "]" * 1000 + "\n",
    "integer_beyond_int_max_str_digits": _phase3_text(**{"dt: 0.1": "dt: 1" + "0" * 5000}),
    "integer_beyond_float_range": _phase3_text(**{"agent_radius: 1.0": "agent_radius: 1" + "0" * 400}),
    "float_beyond_float_range": _phase3_text(**{"duration: 40.0": "duration: 1e999"}),
    "alias_bomb": _phase3_text() + _alias_bomb(),
    "not_utf8": None,
}


@pytest.mark.timeout(60)  # the alias bomb, walked once per reference, would take minutes
@pytest.mark.parametrize("case", sorted(YAML_EDGE_CASES))
def test_hostile_yaml_files_fail_clearly(case: str) -> None:
    """Nesting, number literals and alias chains that break PyYAML or float() become ScenarioError."""
    path = _TMP / f"{case}.yaml"
    text = YAML_EDGE_CASES[case]
    path.write_bytes(b"name: \xff\xfe\n" if text is None else text.encode("utf-8"))
    kind, result = outcome(lambda: load_scenario(path))
    assert kind == "scenario", (kind, result)
    assert result.field and str(result).startswith(f"{result.field}: ") and len(str(result)) > len(result.field) + 2


def test_mapping_nested_too_deep_fails_clearly() -> None:
    deep: dict[str, Any] = {}
    node = deep
    for _ in range(2000):
        node["x"] = {}
        node = node["x"]
    with pytest.raises(ScenarioError, match="nested too deeply"):
        load_scenario({**BASES["phase3"], "controller": deep})


# =========================================================================== tests: infeasible formations


def affine_rank(points: np.ndarray) -> int:
    """rank [points, 1]: 3 when 2-D points affinely span the plane."""
    return int(np.linalg.matrix_rank(np.column_stack([points, np.ones(len(points))]), tol=1e-9))


@given(
    name=st.sampled_from(BASE_NAMES),
    leaders=st.lists(st.integers(1, 7), min_size=3, max_size=7, unique=True),
)
def test_leaders_are_accepted_exactly_when_they_span_the_plane(name: str, leaders: list[int]) -> None:
    """Zhao's formation is universally rigid, so Lemma 3 holds iff the leaders affinely span R^2
    (e.g. agents 2, 4 and 6 lie on one line and must be refused)."""
    data = copy.deepcopy(BASES[name])
    data["formation"]["leaders"] = leaders
    kind, result = outcome(lambda: load_scenario(data))
    spans = affine_rank(np.asarray(BASES[name]["formation"]["nominal"], float)[np.array(leaders) - 1]) == 3
    if spans:
        assert kind == "ok", result
    else:
        assert kind == "infeasible" and result.condition == "lemma3", (kind, result)
        assert "collinear" in str(result)


@given(
    name=st.sampled_from(BASE_NAMES),
    angle=st.floats(0.0, math.pi),
    offset=st.tuples(st.floats(-5.0, 5.0), st.floats(-5.0, 5.0)),
    spots=st.lists(st.floats(-4.0, 4.0), min_size=3, max_size=3, unique=True),
)
def test_collinear_leaders_are_refused(
    name: str, angle: float, offset: tuple[float, float], spots: list[float]
) -> None:
    """Move the leaders' nominal points onto one line: never a silent success."""
    assume(min(abs(a - b) for i, a in enumerate(spots) for b in spots[i + 1 :]) > 1e-3)
    data = copy.deepcopy(BASES[name])
    direction = np.array([math.cos(angle), math.sin(angle)])
    for leader, spot in zip(data["formation"]["leaders"], spots, strict=True):
        data["formation"]["nominal"][leader - 1] = (np.asarray(offset) + spot * direction).tolist()
    kind, result = outcome(lambda: load_scenario(data))
    assert kind != "ok", "collinear leaders accepted"
    if kind == "scenario":
        assert result.field.startswith(("formation", "maneuver")), str(result)


@given(
    name=st.sampled_from(BASE_NAMES),
    angle=st.floats(0.0, math.pi),
    spots=st.lists(st.floats(-4.0, 4.0), min_size=7, max_size=7, unique=True),
)
def test_collinear_formation_is_refused(name: str, angle: float, spots: list[float]) -> None:
    """All nominal points on one line violate Lemma 1."""
    assume(min(abs(a - b) for i, a in enumerate(spots) for b in spots[i + 1 :]) > 1e-3)
    data = copy.deepcopy(BASES[name])
    direction = np.array([math.cos(angle), math.sin(angle)])
    data["formation"]["nominal"] = [(spot * direction).tolist() for spot in spots]
    kind, result = outcome(lambda: load_scenario(data))
    assert kind != "ok", "collinear formation accepted"
    if kind == "infeasible":
        assert result.condition in ("lemma1", "lemma2", "lemma3"), result


@given(name=st.sampled_from(BASE_NAMES), keep=st.lists(st.booleans(), min_size=12, max_size=12))
def test_removing_edges_never_passes_silently(name: str, keep: list[bool]) -> None:
    """Fewer than 2N - 3 edges cannot be rigid in the plane: refused; otherwise it may pass."""
    data = copy.deepcopy(BASES[name])
    edges = [e for e, k in zip(data["formation"]["edges"], keep, strict=True) if k]
    data["formation"]["edges"] = edges
    kind, result = outcome(lambda: load_scenario(data))
    if len(edges) < 2 * 7 - 3:
        assert kind != "ok", f"{len(edges)} edges accepted"
    if kind == "scenario":
        assert result.field.startswith("formation.edges"), str(result)


# =========================================================================== tests: obstacles over agents


@st.composite
def covering_obstacles(draw: st.DrawFn, center: np.ndarray, reach: float) -> dict[str, Any]:
    """An obstacle spec (circle, rectangle or polygon) with ``center`` inside it or within ``reach`` of it,
    active at t = 0."""
    shape = draw(st.sampled_from(["circle", "rect", "polygon"]))
    size = draw(st.floats(0.05, 200.0))
    if shape == "circle":
        angle = draw(st.floats(0.0, 2.0 * math.pi))
        off = draw(st.floats(0.0, size + 0.99 * reach))
        c = center + off * np.array([math.cos(angle), math.sin(angle)])
        spec: dict[str, Any] = {"circle": {"center": c.tolist(), "radius": size}}
    elif shape == "rect":
        width, height = size, draw(st.floats(0.05, 200.0))
        fx, fy = draw(st.floats(0.01, 0.99)), draw(st.floats(0.01, 0.99))
        spec = {"rect": [float(center[0] - fx * width), float(center[1] - fy * height), width, height]}
    else:
        start = draw(st.floats(0.0, 2.0 * math.pi))
        jitter = draw(st.lists(st.floats(-0.4, 0.4), min_size=3, max_size=3))
        angles = [start + k * 2.0 * math.pi / 3.0 + j for k, j in enumerate(jitter)]
        spec = {"polygon": [(center + size * np.array([math.cos(a), math.sin(a)])).tolist() for a in angles]}
    spec["id"] = "intruder"
    spec.update(draw(st.sampled_from([{}, {"appear_at": 0.0}, {"appear_at": -5.0, "vanish_at": 0.5}])))
    return spec


@given(data=st.data())
def test_obstacle_over_an_explicit_start_position_is_refused(data: st.DataObject) -> None:
    """contrast.yaml lists every start position: an obstacle over one (or within agent_radius) is refused."""
    loaded = LOADED["contrast"]
    k = data.draw(st.integers(0, loaded.num_agents - 1), label="agent")
    spec = data.draw(covering_obstacles(loaded.p0[k], loaded.agent_radius), label="obstacle")
    scenario = copy.deepcopy(BASES["contrast"])
    scenario["obstacles"].append(spec)
    with pytest.raises(ScenarioError) as info:
        load_scenario(scenario)
    err = info.value
    match = re.fullmatch(r"initial\.positions\[(\d+)\]", err.field)
    assert match, str(err)
    assert "'intruder'" in str(err) and f"agent {int(match.group(1)) + 1} " in str(err), str(err)


@settings(max_examples=20)
@given(
    margin=st.floats(0.0, 100.0),
    shape=st.sampled_from(["circle", "rect"]),
    appear=st.sampled_from([None, 0.0, -1.0]),
)
def test_obstacle_over_the_whole_random_box_is_refused(margin: float, shape: str, appear: float | None) -> None:
    """phase3.yaml draws its start positions in a box: covering all of it leaves no place to start."""
    scenario = copy.deepcopy(BASES["phase3"])
    box = scenario["initial"]["positions"]["random_box"]
    (x0, y0), (x1, y1) = box["min"], box["max"]
    if shape == "rect":
        spec: dict[str, Any] = {"rect": [x0 - margin, y0 - margin, x1 - x0 + 2 * margin, y1 - y0 + 2 * margin]}
    else:
        center = [(x0 + x1) / 2, (y0 + y1) / 2]
        spec = {"circle": {"center": center, "radius": math.hypot(x1 - x0, y1 - y0) / 2 + margin}}
    if appear is not None:
        spec["appear_at"] = appear
    scenario["obstacles"].append(spec)
    with pytest.raises(ScenarioError) as info:
        load_scenario(scenario)
    assert info.value.field == "initial.positions.random_box", str(info.value)
    assert "could not place agent 1 " in str(info.value)


def test_the_independent_checks_can_fail() -> None:
    """The checks of a loaded scenario are real: an obstacle over a start position trips them."""
    loaded = LOADED["contrast"]
    inside = [Circle(center=tuple(loaded.p0[0]), radius=5.0), Rectangle(*(loaded.p0[0] - 1.0), 2.0, 2.0)]
    inside.append(Polygon(vertices=[tuple(loaded.p0[0] + v) for v in ((-3, -3), (3, -3), (0, 3))]))
    for obstacle in inside:
        with pytest.raises(AssertionError, match="inside obstacle"):
            _check_clear_at_start(dataclasses.replace(loaded, obstacles=[obstacle]))
