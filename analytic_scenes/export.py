"""Exporters: neutral JSON (lossless round trip), Mitsuba 3 dict and XML.

The Mitsuba form is built once as a neutral tree of plugins (plain dicts whose
values are numbers, strings, bools, nested plugins, or tagged tuples
``("rgb", v)``, ``("point", v)``, ``("matrix", m)``, ``("lookat", o, t, u)``);
:func:`to_mitsuba_dict` turns it into a dict for ``mi.load_dict`` and
:func:`to_mitsuba_xml` into XML for ``mi.load_file``.
"""
from __future__ import annotations

import dataclasses
import json

import numpy as np

from . import model as m

__all__ = ["to_json", "from_json", "scene_to_data", "scene_from_data", "mitsuba_tree",
           "to_mitsuba_dict", "to_mitsuba_xml", "UnsupportedExport"]

FORMAT_VERSION = 1


class UnsupportedExport(ValueError):
    """The scene uses something the target format cannot express."""


_KINDS = {
    "sphere": m.Sphere, "rectangle": m.Rectangle, "disk": m.Disk,
    "lambertian": m.Lambertian, "black": m.Black, "phong": m.Phong, "mirror": m.Mirror,
    "dielectric": m.Dielectric, "roughconductor": m.RoughConductor, "mixture": m.Mixture,
    "environment": m.Environment, "area": m.AreaEmitter, "point": m.PointLight,
}


# ------------------------------------------------------------------- JSON
def _encode(obj):
    if dataclasses.is_dataclass(obj):
        out = {}
        if hasattr(obj, "kind"):
            out["kind"] = obj.kind
        for f in dataclasses.fields(obj):
            if f.name == "kind":
                continue
            out[f.name] = _encode(getattr(obj, f.name))
        return out
    if isinstance(obj, tuple):
        return [_encode(x) for x in obj]
    return obj


def scene_to_data(scene: m.Scene) -> dict:
    return {"format": "furnace-scene", "version": FORMAT_VERSION,
            "camera": _encode(scene.camera),
            "objects": [_encode(o) for o in scene.objects],
            "environment": _encode(scene.environment) if scene.environment else None,
            "point_lights": [_encode(p) for p in scene.point_lights]}


def _decode(data, where: str):
    try:
        return _decode_unchecked(data, where)
    except m.SceneError:
        raise
    except (TypeError, ValueError, AttributeError, KeyError) as e:   # a value of the wrong type or shape
        raise m.SceneError(f"{where}: {_one_line(e)}") from None


def _one_line(e: Exception) -> str:
    return " ".join(str(e).split()) or type(e).__name__


def _decode_unchecked(data, where: str):
    if not isinstance(data, dict) or "kind" not in data:
        raise m.SceneError(f"{where}: expected an object with a 'kind', got {data!r}")
    cls = _KINDS.get(data["kind"]) if isinstance(data["kind"], str) else None
    if cls is None:
        raise m.SceneError(f"{where}: unknown kind {data['kind']!r}")
    kw = {k: v for k, v in data.items() if k != "kind"}
    if cls is m.Mixture:
        kw["components"] = tuple(_decode(c, f"{where}.components[{i}]") for i, c in enumerate(kw.get("components", ())))
        kw["weights"] = tuple(kw.get("weights", ()))
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    extra = set(kw) - names
    if extra:
        raise m.SceneError(f"{where}: unknown field(s) {sorted(extra)} for {data['kind']}")
    return cls(**kw)


def scene_from_data(data: dict) -> m.Scene:
    """A Scene from decoded JSON; anything malformed is a one-line SceneError naming where."""
    try:
        return _scene_from_data(data)
    except m.SceneError as e:
        raise m.SceneError(_one_line(e)) from None
    except (TypeError, ValueError, AttributeError, KeyError) as e:
        raise m.SceneError(f"scene: {_one_line(e)}") from None


def _scene_from_data(data: dict) -> m.Scene:
    if not isinstance(data, dict) or data.get("format") != "furnace-scene":
        raise m.SceneError("not a furnace scene: missing \"format\": \"furnace-scene\"")
    if data.get("version") != FORMAT_VERSION:
        raise m.SceneError(f"unsupported furnace scene version {data.get('version')!r} (expected {FORMAT_VERSION})")
    try:
        cam = data["camera"]
        camera = m.Camera(**{k: v for k, v in cam.items() if k != "kind"})
    except m.SceneError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise m.SceneError(f"camera: {_one_line(e)}") from None
    objs = []
    for key in ("objects", "point_lights"):
        if not isinstance(data.get(key, []), list):
            raise m.SceneError(f"{key}: expected a list, got {type(data[key]).__name__}")
    for i, o in enumerate(data.get("objects", [])):
        if not isinstance(o, dict) or "shape" not in o:
            raise m.SceneError(f"objects[{i}]: expected an object with a 'shape'")
        em = o.get("emitter")
        objs.append(m.Object(_decode(o["shape"], f"objects[{i}].shape"),
                             _decode(o.get("material", {"kind": "black"}), f"objects[{i}].material"),
                             _decode(em, f"objects[{i}].emitter") if em is not None else None))
    env = data.get("environment")
    pls = [_decode(p, f"point_lights[{i}]") for i, p in enumerate(data.get("point_lights", []))]
    return m.Scene(camera, tuple(objs), _decode(env, "environment") if env is not None else None, tuple(pls))


def to_json(scene: m.Scene, indent: int | None = 2) -> str:
    return json.dumps(scene_to_data(scene), indent=indent)


def from_json(text: str) -> m.Scene:
    try:
        data = json.loads(text)
    except RecursionError:
        raise m.SceneError("scene JSON is nested too deeply to be a scene") from None
    except ValueError as e:            # (JSONDecodeError, and an integer of more than 4300 digits)
        raise m.SceneError(f"scene JSON is malformed: {str(e)[:200]}") from None
    try:
        return scene_from_data(data)
    except RecursionError:
        raise m.SceneError("scene JSON is nested too deeply to be a scene") from None


# ---------------------------------------------------------------- Mitsuba
def _rgb(v):
    return ("rgb", [float(x) for x in v])


def _frame(n):
    n = np.asarray(n, float)
    n = n / np.linalg.norm(n)
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t = np.cross(n, a)
    t /= np.linalg.norm(t)
    return t, np.cross(n, t), n


def _matrix(cols, trans):
    mat = np.eye(4)
    for i, c in enumerate(cols):
        mat[:3, i] = c
    mat[:3, 3] = trans
    return ("matrix", mat.tolist())


def _bsdf(mat) -> dict:
    k = mat.kind
    if k == "lambertian":
        return {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": _rgb(mat.albedo)}}
    if k == "black":
        return {"type": "diffuse", "reflectance": _rgb((0.0, 0.0, 0.0))}
    if k == "mirror":
        return {"type": "twosided", "bsdf": {"type": "conductor", "material": "none",
                                              "specular_reflectance": _rgb(mat.reflectance)}}
    if k == "dielectric":
        return {"type": "dielectric", "int_ior": float(mat.ior), "ext_ior": 1.0}
    if k == "roughconductor":
        if mat.shadowing != "separable":
            raise UnsupportedExport("Mitsuba 3's roughconductor has the separable Smith G only: a GGX with "
                                    f"{'height-correlated' if mat.shadowing == 'correlated' else mat.shadowing} "
                                    "shadowing cannot be exported to Mitsuba")
        return {"type": "twosided", "bsdf": {"type": "roughconductor", "material": "none", "distribution": "ggx",
                                              "alpha": float(mat.alpha), "sample_visible": True,
                                              "specular_reflectance": _rgb(mat.reflectance)}}
    if k == "phong":
        raise UnsupportedExport("Mitsuba 3 has no Phong BSDF: scenes with a Phong material cannot be exported to Mitsuba")
    if k == "mixture":
        comps = list(mat.components)
        weights = list(mat.weights)
        if sum(weights) < 1.0 - 1e-12:
            comps.append(m.Black())
            weights.append(1.0 - sum(weights))
        return _blend(comps, weights)
    raise UnsupportedExport(f"material kind {k!r} has no Mitsuba form")


def _blend(comps, weights):
    if len(comps) == 1:
        return _bsdf(comps[0])
    total = sum(weights)
    # blendbsdf: (1 - weight) * bsdf_0 + weight * bsdf_1
    return {"type": "blendbsdf", "weight": float(1.0 - weights[0] / total),
            "bsdf_0": _bsdf(comps[0]), "bsdf_1": _blend(comps[1:], weights[1:])}


def _shape(obj: m.Object, ply: str | None = None) -> dict:
    s = obj.shape
    if ply is not None:          # the object's triangles (analytic_scenes.mesh), flat shaded
        d = {"type": "ply", "filename": ply, "face_normals": True}
    elif isinstance(s, m.Sphere):
        d = {"type": "sphere", "center": ("point", list(s.center)), "radius": float(s.radius)}
        if s.inward:
            d["flip_normals"] = True
    elif isinstance(s, m.Rectangle):
        e0, e1 = np.asarray(s.edge0), np.asarray(s.edge1)
        centre = np.asarray(s.corner) + 0.5 * (e0 + e1)
        d = {"type": "rectangle", "to_world": _matrix([0.5 * e0, 0.5 * e1, s.normal], centre)}
    else:
        t, b, n = _frame(s.normal)
        d = {"type": "disk", "to_world": _matrix([s.radius * t, s.radius * b, n], s.center)}
    d["bsdf"] = _bsdf(obj.material)
    if obj.emitter is not None:
        d["emitter"] = {"type": "area", "radiance": _rgb(obj.emitter.radiance)}
    return d


def _clip_range(scene: m.Scene) -> tuple[float, float]:
    """Mitsuba's near and far clip (defaults 1e-2 and 1e4) widened to the scene: a scene scaled by
    1e-4 lies wholly inside the default near clip, one scaled by 1e4 beyond the far clip, and
    both rendered black (found by ``furnace stress``'s scaled family). Written only where they
    differ from the defaults (a scene within a unit and 1e3 of the camera exports as before)."""
    o = np.asarray(scene.camera.origin, float)
    reach = 0.0
    for obj in scene.objects:
        s = obj.shape
        if isinstance(s, m.Sphere):
            reach = max(reach, float(np.linalg.norm(np.asarray(s.center) - o)) + s.radius)
        elif isinstance(s, m.Rectangle):
            reach = max(reach, max(float(np.linalg.norm(v - o)) for v in s.vertices()))
        else:
            reach = max(reach, float(np.linalg.norm(np.asarray(s.center) - o)) + s.radius)
    reach = reach or 1.0
    return (1e-3 * reach if reach < 1.0 else 1e-2), max(1e4, 10.0 * reach)


def mitsuba_rfilter(pixel_filter="box") -> tuple[dict, bool]:
    """Mitsuba's reconstruction filter for a pixel filter (:mod:`analytic_scenes.filters`) and its
    film's ``sample_border`` (True for an ``@open`` support); UnsupportedExport for one Mitsuba
    does not have (Blackman-Harris; a Gaussian cut elsewhere than 4 deviations; Mitchell off radius 2)."""
    from .filters import parse_filter
    f = parse_filter(pixel_filter)
    if f.kind == "box":
        rf = {"type": "box"}
    elif f.kind == "tent":
        rf = {"type": "tent", "radius": f.params[0]}
    elif f.kind == "gaussian" and abs(f.params[1] - 4 * f.params[0]) <= 1e-12 * f.params[1]:
        rf = {"type": "gaussian", "stddev": f.params[0]}
    elif f.kind == "mitchell" and f.params[2] == 2.0:
        rf = {"type": "mitchell", "B": f.params[0], "C": f.params[1]}
    else:
        raise UnsupportedExport(f"Mitsuba 3 has no {f.text} pixel filter (its gaussian is cut at 4 deviations, its "
                                "mitchell has radius 2, and it has no blackman-harris)")
    return rf, f.border == "open"


def mitsuba_tree(scene: m.Scene, *, integrator: dict | None = None, spp: int = 16, seed: int = 0,
                 pixel_filter="box", meshes: list | None = None) -> dict:
    """Neutral plugin tree for Mitsuba 3 (box filter unless told, fov along y). ``meshes``: a PLY
    path (or None) per object, for a renderer given the triangles another one meshed (spheres and
    disks of :mod:`analytic_scenes.mesh`)."""
    rfilter, border = mitsuba_rfilter(pixel_filter)
    cam = scene.camera
    tree: dict = {"type": "scene"}
    tree["integrator"] = integrator or {"type": "path", "max_depth": -1}
    near, far = _clip_range(scene)
    clip = {k: v for k, v, default in (("near_clip", near, 1e-2), ("far_clip", far, 1e4)) if v != default}
    tree["sensor"] = {
        "type": "perspective", "fov": float(cam.fov), "fov_axis": "y", **clip,
        "to_world": ("lookat", list(cam.origin), list(cam.target), list(cam.up)),
        "film": {"type": "hdrfilm", "width": cam.width, "height": cam.height,
                 "pixel_format": "rgb", "component_format": "float32", "rfilter": rfilter,
                 **({"sample_border": True} if border else {})},
        "sampler": {"type": "independent", "sample_count": int(spp), "seed": int(seed)},
    }
    for i, obj in enumerate(scene.objects):
        tree[f"shape_{i}"] = _shape(obj, meshes[i] if meshes else None)
    if scene.environment is not None:
        tree["environment"] = {"type": "constant", "radiance": _rgb(scene.environment.radiance)}
    for i, p in enumerate(scene.point_lights):
        tree[f"point_{i}"] = {"type": "point", "position": ("point", list(p.position)),
                              "intensity": _rgb(p.intensity)}
    return tree


def to_mitsuba_dict(scene: m.Scene, **kw) -> dict:
    """Dict for ``mi.load_dict``; needs a Mitsuba variant already set."""
    import mitsuba as mi

    def conv(v):
        if isinstance(v, dict):
            return {k: conv(x) for k, x in v.items()}
        if isinstance(v, tuple):
            tag = v[0]
            if tag == "rgb":
                return {"type": "rgb", "value": v[1]}
            if tag == "point":
                return mi.ScalarPoint3f(*v[1])
            if tag == "matrix":
                return mi.ScalarTransform4f(v[1])
            if tag == "lookat":
                return mi.ScalarTransform4f().look_at(origin=v[1], target=v[2], up=v[3])
        return v
    return conv(mitsuba_tree(scene, **kw))


_CATEGORY = {"integrator": "integrator", "sensor": "sensor", "film": "film", "rfilter": "rfilter",
             "sampler": "sampler", "bsdf": "bsdf", "bsdf_0": "bsdf", "bsdf_1": "bsdf",
             "emitter": "emitter", "environment": "emitter", "nested": "integrator"}


def _fmt(x) -> str:
    return repr(float(x))


def _quoteattr(v: str) -> str:
    """``xml.sax.saxutils.quoteattr``, imported when a file is written: the module imports
    ``urllib.request`` (http, ssl, email), 30 ms of every furnace command's start."""
    from xml.sax.saxutils import quoteattr as q
    return q(v)


def _xml_node(name: str, node: dict, indent: int, tag: str | None = None) -> list[str]:
    pad = "    " * indent
    tag = tag or _CATEGORY.get(name) or ("shape" if name.startswith("shape_") else
                                          "emitter" if name.startswith("point_") else "bsdf")
    attrs = f"type={_quoteattr(node['type'])}"
    if name not in _CATEGORY and not name.startswith(("shape_", "point_")) and tag != "scene":
        attrs += f" name={_quoteattr(name)}"
    elif name in ("bsdf_0", "bsdf_1", "nested"):
        attrs += f" name={_quoteattr(name)}"
    lines = [f"{pad}<{tag} {attrs}>"]
    for k, v in node.items():
        if k == "type":
            continue
        lines += _xml_value(k, v, indent + 1)
    lines.append(f"{pad}</{tag}>")
    return lines


def _xml_value(k, v, indent) -> list[str]:
    pad = "    " * indent
    if isinstance(v, dict):
        return _xml_node(k, v, indent)
    if isinstance(v, bool):
        return [f'{pad}<boolean name="{k}" value="{str(v).lower()}"/>']
    if isinstance(v, int):
        return [f'{pad}<integer name="{k}" value="{v}"/>']
    if isinstance(v, float):
        return [f'{pad}<float name="{k}" value="{_fmt(v)}"/>']
    if isinstance(v, str):
        return [f'{pad}<string name="{k}" value={_quoteattr(v)}/>']
    if isinstance(v, tuple):
        tag = v[0]
        if tag == "rgb":
            return [f'{pad}<rgb name="{k}" value="{", ".join(_fmt(x) for x in v[1])}"/>']
        if tag == "point":
            x, y, z = (_fmt(c) for c in v[1])
            return [f'{pad}<point name="{k}" x="{x}" y="{y}" z="{z}"/>']
        if tag == "matrix":
            vals = " ".join(_fmt(x) for row in v[1] for x in row)
            return [f'{pad}<transform name="{k}">', f'{pad}    <matrix value="{vals}"/>', f"{pad}</transform>"]
        if tag == "lookat":
            o, t, u = (", ".join(_fmt(c) for c in a) for a in v[1:])
            return [f'{pad}<transform name="{k}">', f'{pad}    <lookat origin="{o}" target="{t}" up="{u}"/>',
                    f"{pad}</transform>"]
    raise TypeError(f"cannot write {k}={v!r} as Mitsuba XML")


def to_mitsuba_xml(scene: m.Scene, **kw) -> str:
    tree = mitsuba_tree(scene, **kw)
    lines = ['<?xml version="1.0" encoding="utf-8"?>', '<scene version="3.0.0">']
    for k, v in tree.items():
        if k == "type":
            continue
        lines += _xml_value(k, v, 1)
    lines.append("</scene>")
    return "\n".join(lines) + "\n"
