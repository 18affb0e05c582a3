"""Bad-scene fuzzing: whatever the input, only SceneError escapes, in one line that names a field."""
import copy

import pytest
import yaml
from conftest import picard_scene
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from epframework.config import _loc_part, load_scene, validate_scene
from epframework.errors import SceneError

SECTIONS = ("lattice", "kernel", "rule", "driver", "observables", "numerics", "output", "seed", "description")
FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(min_value=-(10**30), max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6),
    st.sampled_from(["eshelby", "picard", "quasistatic", "xmin", "stress", "auto", "zero", "float32", "", "nope"]),
)
junk = st.recursive(
    scalars,
    lambda c: st.one_of(st.lists(c, max_size=3), st.dictionaries(st.one_of(st.text(max_size=5), st.integers()), c, max_size=3)),
    max_leaves=6,
)


def _paths(d, pre=()):
    if pre:
        yield pre
    if isinstance(d, dict):
        for k, v in d.items():
            yield from _paths(v, pre + (k,))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            yield from _paths(v, pre + (i,))


BASE = picard_scene()
PATHS = list(_paths(BASE))


@st.composite
def bad_scenes(draw):
    """A valid scene with 1–3 mutations: a value replaced by junk (random types, out-of-range numbers,
    wrong plugin names), a key removed, or an extra key added — at any depth, the top level included."""
    d = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(PATHS + [()]))
        op = draw(st.sampled_from(["junk", "delete", "extra"]))
        parent, obj = None, d
        try:
            for k in path:
                parent, obj = obj, obj[k]
        except (KeyError, IndexError, TypeError):
            continue  # an earlier mutation removed or replaced this path
        if op == "extra" and isinstance(obj, dict):
            obj[draw(st.text(max_size=6))] = draw(junk)
        elif path and op == "delete" and isinstance(parent, (dict, list)):
            del parent[path[-1]]
        elif path and isinstance(parent, (dict, list)):
            parent[path[-1]] = draw(junk)
    return d


def names_a_field(msg, data):
    """The message is one line that starts with a dotted location whose head is a scene section
    or a key of the input, written as config.py writes locations (odd keys quoted with repr):
    ``kernel.eshelby.kappa: ...``, ``observables[0].xmin.foo: ...``, ``':': Extra inputs ...``."""
    if "\n" in msg:
        return False
    heads = set(SECTIONS) | ({_loc_part(k) for k in data} if isinstance(data, dict) else set())
    return any(msg.startswith(h) and msg[len(h):len(h) + 1] in (".", "[", ":") for h in heads)


@FUZZ
@given(bad_scenes())
@pytest.mark.slow
def test_fuzzed_scenes_give_one_line_naming_a_field(data):
    try:
        validate_scene(data)
    except SceneError as e:
        assert names_a_field(str(e), data), str(e)


@pytest.mark.slow
def test_the_fuzzer_makes_invalid_scenes():
    """Guard against a fuzzer that only produces valid scenes (which would test nothing)."""
    errors = []

    @FUZZ
    @given(bad_scenes())
    def collect(data):
        try:
            validate_scene(data)
        except SceneError as e:
            errors.append(str(e))

    collect()
    assert len(errors) > 150
    heads = {e.split(".")[0].split(":")[0].split("[")[0] for e in errors}
    assert {"lattice", "kernel", "driver", "observables", "numerics"} <= heads, heads


@FUZZ
@given(st.one_of(junk, st.lists(junk), scalars))
@pytest.mark.slow
def test_non_mapping_scene(data):
    if isinstance(data, dict):
        return
    with pytest.raises(SceneError, match=r"^scene: should be a mapping of sections"):
        validate_scene(data)


YAML_BITS = ["lattice:", " {shape: [8, 8]}", "\n", "kernel: ", "{name: eshelby", "}", "[", "]", ": :", "- ", "&a ", "*a",
             "!!int ", "!!float x", "2001-13-45", "'", '"', "\t", "? ", "%YAML 1.1\n", "---\n", "...", "!!python/name:os.system",
             "\x00", "{", ",", "#", "|\n  x", "~"]


@settings(max_examples=300, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
@given(st.one_of(st.lists(st.sampled_from(YAML_BITS), max_size=12).map("".join), st.text(max_size=40)))
@pytest.mark.slow
def test_malformed_yaml_gives_one_line(tmp_path_factory, text):
    p = tmp_path_factory.mktemp("y") / "scene.yaml"
    p.write_text(text, encoding="utf-8", errors="surrogatepass")
    try:
        load_scene(p)
    except SceneError as e:
        msg = str(e)
        assert "\n" not in msg
        try:
            data = yaml.safe_load(text)
        except Exception:
            assert msg.startswith(f"{p}: malformed YAML"), msg
            return
        if isinstance(data, dict):
            assert names_a_field(msg, data), msg
        else:
            assert msg.startswith(f"{p}: a scene must be a mapping"), msg


@pytest.mark.parametrize(
    "text",
    ["lattice: 2001-13-45", "lattice: !!int 0x", "lattice: !!float abc", "k: " + "[" * 3000 + "]" * 3000,
     "lattice: {shape: &a [*a]}", "? [a]\n: b", "lattice: !!python/object:os.system {}"],
    ids=["bad-date", "bad-int", "bad-float", "deep", "recursive-alias", "unhashable-key", "python-tag"],
)
@pytest.mark.slow
def test_yaml_edge_cases(tmp_path, text):
    p = tmp_path / "s.yaml"
    p.write_text(text)
    with pytest.raises(SceneError) as e:
        load_scene(p)
    assert "\n" not in str(e.value)


@FUZZ
@given(st.lists(st.text(alphabet="abcdefghiklmnoprstuv_.0123456789-=[]{}: ", max_size=24), max_size=3))
@pytest.mark.slow
def test_fuzzed_overrides(tmp_path_factory, overrides):
    p = tmp_path_factory.mktemp("o") / "scene.yaml"
    p.write_text(yaml.safe_dump(picard_scene()))
    try:
        load_scene(p, overrides)
    except SceneError as e:
        msg = str(e)
        assert "\n" not in msg
        assert msg.startswith("--set ") or names_a_field(msg, {**picard_scene(), **{o.split("=")[0].strip().split(".")[0]: 0
                                                                                      for o in overrides}}), msg


@pytest.mark.parametrize(
    "override,expect",
    [
        ("observables.9.name=x", "--set observables.9.name: observables is a list of 4 item(s)"),
        ("lattice.shape.x=1", "--set lattice.shape.x: lattice.shape is a list of 2 item(s); 'x' is not one of"),
        ("lattice..shape=1", "--set 'lattice..shape': empty part in the dotted key"),
        ("seed.x=1", "--set seed.x: seed is not a section (int)"),
        ("kernel.name=[1]", "kernel.name: should be a plugin name (a string), got list"),
        ("lattice.:=1", "lattice.':': Extra inputs are not permitted"),
    ],
)
def test_override_messages(tmp_path, override, expect):
    p = tmp_path / "scene.yaml"
    p.write_text(yaml.safe_dump(picard_scene()))
    with pytest.raises(SceneError) as e:
        load_scene(p, [override])
    assert str(e.value).startswith(expect), str(e.value)
