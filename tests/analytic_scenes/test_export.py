"""Exporters: JSON round trip, and every Mitsuba export loads in scalar_rgb."""
import json

import numpy as np
import pytest

import analytic_scenes as A
from analytic_scenes import export as X
from analytic_scenes.model import SceneError


@pytest.mark.parametrize("name", A.names())
def test_json_round_trip_is_lossless(name):
    s = A.get(name).scene(7, 5)
    assert X.from_json(X.to_json(s)) == s


@pytest.mark.mitsuba
@pytest.mark.parametrize("name", A.names())
def test_every_exported_scene_loads_in_mitsuba(name, mitsuba_scalar, tmp_path):
    mi = mitsuba_scalar
    s = A.get(name).scene(8, 6)
    try:
        xml = X.to_mitsuba_xml(s)
    except X.UnsupportedExport as e:
        # the only constructs Mitsuba 3 lacks: Phong, and GGX with height-correlated shadowing
        assert "Phong" in str(e) or "separable Smith G only" in str(e)
        return
    path = tmp_path / f"{name}.xml"
    path.write_text(xml)
    scene = mi.load_file(str(path))
    img = np.array(mi.render(scene, spp=4))
    assert img.shape == (6, 8, 3)
    scene2 = mi.load_dict(X.to_mitsuba_dict(s))
    assert np.array(mi.render(scene2, spp=4)).shape == (6, 8, 3)


@pytest.mark.parametrize("text,msg", [
    ("{not json", "malformed"),
    (json.dumps({"format": "other"}), "not a furnace scene"),
    (json.dumps({"format": "furnace-scene", "version": 99}), "version"),
    (json.dumps({"format": "furnace-scene", "version": 1, "camera": {"fov": 200}}), "Camera.fov"),
    (json.dumps({"format": "furnace-scene", "version": 1, "camera": {},
                 "objects": [{"shape": {"kind": "torus"}}]}), "unknown kind 'torus'"),
    (json.dumps({"format": "furnace-scene", "version": 1, "camera": {},
                 "objects": [{"shape": {"kind": "sphere", "radius": -1}}]}), "Sphere.radius"),
])
def test_malformed_json_is_refused_clearly(text, msg):
    with pytest.raises(SceneError, match=msg):
        X.from_json(text)
