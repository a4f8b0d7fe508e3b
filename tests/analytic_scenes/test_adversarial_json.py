"""The scene JSON reader under malformed and adversarial input (hypothesis): a scene, or a
one-line SceneError that names where -- never another exception."""
import json
import math

from hypothesis import HealthCheck, given, settings, strategies as st

import analytic_scenes as A
from analytic_scenes.export import from_json, to_json
from analytic_scenes.model import SceneError

BASES = [json.loads(to_json(A.get(n).scene(4, 4))) for n in ("closed-furnace-0.5", "rect-lights-plane",
                                                              "mixture-furnace", "point-light-sphere")]
JUNK = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True, allow_infinity=True),
                 st.text(max_size=5), st.lists(st.integers(0, 3), max_size=4), st.just({}), st.just({"kind": "nope"}),
                 st.just([math.nan, 0, 0]), st.just([1e308, 1e308, 1e308]), st.just([0, 0, 0]))


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


def _set(node, path, value, delete=False):
    for p in path[:-1]:
        node = node[p]
    if delete and isinstance(node, dict):
        node.pop(path[-1], None)
    else:
        node[path[-1]] = value


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, len(BASES) - 1), st.data(), JUNK, st.booleans())
def test_mutated_scene_json_gives_a_scene_or_a_one_line_scene_error(b, data, junk, delete):
    doc = json.loads(json.dumps(BASES[b]))
    paths = [p for p in _paths(doc) if p]
    path = data.draw(st.sampled_from(paths))
    _set(doc, path, junk, delete)
    try:
        scene = from_json(json.dumps(doc))
    except SceneError as e:
        msg = str(e)
        assert msg and "\n" not in msg, msg
    else:
        assert isinstance(scene, A.Scene)


@given(st.text(max_size=40))
def test_any_text_gives_a_scene_error(text):
    try:
        from_json(text)
    except SceneError as e:
        assert "\n" not in str(e)
