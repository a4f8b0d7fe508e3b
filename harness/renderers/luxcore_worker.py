"""LuxCoreRender behind furnace's adapter protocol, run as its own process.

Started by :mod:`harness.renderers.luxcore` with an interpreter that has ``pyluxcore`` (the same
one as furnace's: pyluxcore prints on import and is kept out of furnace's own process). It reads
one JSON request per line on stdin -- ``{"scene": <furnace-scene JSON>, "meshes": [PLY path per
object], "spp": N, "seed": S, "config": {LuxCore render property: value}, "output": PATH}`` --
builds the scene (cached while it stays the same), renders it until the film holds at least N
samples per pixel, writes the linear RGB film (float32, rows top to bottom) and the per-pixel
sample counts to PATH (``.npz``), and answers one JSON line ``{"ok": true, ...}`` or
``{"error": "..."}`` after the marker ``FURNACE-LUXCORE``.

The scene as LuxCore's own conventions read it (``src/slg`` of LuxCoreRender 2.x):

* a triangle light's radiance is ``emission`` x ``emission.gain`` (with ``emission.power`` 0 the
  gain is used as is; ``material.cpp: UpdateEmittedFactor``), front side only;
* the constant environment is ``gain`` x ``color`` (``constantinfinitelight.cpp``);
* a point light's radiant intensity is ``gain`` x ``color`` / (4 pi) (``pointlight.cpp:
  Illuminate``), so gain = 4 pi;
* the perspective camera's ``fieldofview`` is that of the image's longer side
  (``projective.cpp``: the screen window is [-1, 1] along it).
"""
import json
import math
import os
import sys
import time

import numpy as np   # (before pyluxcore: its malloc proxy makes a later numpy import crash)

_MARK = "FURNACE-LUXCORE "
SHIFT = -1.0
"""The screen window moves by this many pixels (see scene_properties)."""


def _vec(a):
    return " ".join(repr(float(x)) for x in a)


def _material(props, name, mat, emitter):
    """Properties of one furnace material (a mixture as nested ``mix``), with its emission."""
    k = mat["kind"]
    p = f"scene.materials.{name}"
    if k == "lambertian":
        props[f"{p}.type"] = "matte"
        props[f"{p}.kd"] = mat["albedo"]
    elif k == "black":
        props[f"{p}.type"] = "matte"
        props[f"{p}.kd"] = [0.0, 0.0, 0.0]
    elif k == "mirror":
        props[f"{p}.type"] = "mirror"
        props[f"{p}.kr"] = mat.get("reflectance", [1.0, 1.0, 1.0])
    elif k == "dielectric":
        props[f"{p}.type"] = "glass"
        props[f"{p}.kr"] = [1.0, 1.0, 1.0]
        props[f"{p}.kt"] = [1.0, 1.0, 1.0]
        props[f"{p}.interiorior"] = float(mat["ior"])
        props[f"{p}.exteriorior"] = 1.0
    elif k == "roughconductor":
        # LuxCore's metal2: D is GGX with alpha^2 = uroughness * vroughness, G Schlick's (the scene
        # model's shadowing "schlick"); F = 1 through a constant fresnel texture of the reflectance
        props[f"scene.textures.{name}_fresnel.type"] = "fresnelcolor"
        props[f"scene.textures.{name}_fresnel.kr"] = mat.get("reflectance", [1.0, 1.0, 1.0])
        props[f"{p}.type"] = "metal2"
        props[f"{p}.fresnel"] = f"{name}_fresnel"
        props[f"{p}.uroughness"] = float(mat["alpha"])
        props[f"{p}.vroughness"] = float(mat["alpha"])
    elif k == "mixture":
        comps, weights = mat["components"], [float(w) for w in mat["weights"]]
        if len(comps) == 1:
            return _material(props, name, comps[0], emitter)
        # mix(a, rest, amount = share of the rest): the weights renormalised at each level
        first, rest_w = weights[0], sum(weights[1:])
        _material(props, f"{name}_a", comps[0], None)
        _material(props, f"{name}_b", {"kind": "mixture", "components": comps[1:], "weights": weights[1:]}, None)
        props[f"{p}.type"] = "mix"
        props[f"{p}.material1"] = f"{name}_a"
        props[f"{p}.material2"] = f"{name}_b"
        props[f"{p}.amount"] = rest_w / (first + rest_w)
    else:
        raise ValueError(f"LuxCore has no material for {k!r}")
    if emitter is not None:
        props[f"{p}.emission"] = emitter["radiance"]
        props[f"{p}.emission.gain"] = [1.0, 1.0, 1.0]
        props[f"{p}.emission.power"] = 0.0
        props[f"{p}.emission.efficiency"] = 0.0
        props[f"{p}.emission.theta"] = 90.0
    return name


def scene_properties(data, meshes, material_overrides=None) -> dict:
    cam = data["camera"]
    w, h = int(cam["width"]), int(cam["height"])
    fov = float(cam["fov"])
    if w > h:        # LuxCore's fov is along the longer side; furnace's is vertical
        fov = math.degrees(2.0 * math.atan(math.tan(math.radians(fov) / 2.0) * w / h))
    # LuxCore's screen window for this aspect (projective.cpp), moved by one pixel: its perspective
    # camera maps film row y to raster H - 1 - y - v (perspective.cpp: "filmHeight - filmY - 1"), one
    # pixel off the window it declares, so every row would see the next row's footprint
    frame = w / h
    sw = [-frame, frame, -1.0, 1.0] if frame < 1 else [-1.0, 1.0, -1.0 / frame, 1.0 / frame]
    step = (sw[3] - sw[2]) / h
    sw[2], sw[3] = sw[2] + SHIFT * step, sw[3] + SHIFT * step
    props = {"scene.camera.type": "perspective",
             "scene.camera.lookat.orig": cam["origin"], "scene.camera.lookat.target": cam["target"],
             "scene.camera.up": cam["up"], "scene.camera.fieldofview": fov, "scene.camera.screenwindow": sw}
    for i, (obj, ply) in enumerate(zip(data["objects"], meshes)):
        props[f"scene.shapes.shape{i}.type"] = "mesh"
        props[f"scene.shapes.shape{i}.ply"] = ply
        _material(props, f"mat{i}", obj["material"], obj.get("emitter"))
        for k, v in (material_overrides or {}).items():
            if obj.get("emitter") is not None or not k.startswith("emission."):
                props[f"scene.materials.mat{i}.{k}"] = v
        props[f"scene.objects.obj{i}.shape"] = f"shape{i}"
        props[f"scene.objects.obj{i}.material"] = f"mat{i}"
    env = data.get("environment")
    if env is not None and max(env["radiance"]) > 0:
        props["scene.lights.environment.type"] = "constantinfinite"
        props["scene.lights.environment.color"] = env["radiance"]
        props["scene.lights.environment.gain"] = [1.0, 1.0, 1.0]
    for i, pl in enumerate(data.get("point_lights", [])):
        props[f"scene.lights.point{i}.type"] = "point"
        props[f"scene.lights.point{i}.position"] = pl["position"]
        props[f"scene.lights.point{i}.color"] = pl["intensity"]
        props[f"scene.lights.point{i}.gain"] = [4.0 * math.pi] * 3
    return props


def _props(lux, d: dict):
    p = lux.Properties()
    for k, v in d.items():
        p.Set(lux.Property(k, [float(x) for x in v] if isinstance(v, (list, tuple)) else v))
    return p


def render(lux, scene, data, spp, seed, config, output):
    """Renders until every pixel holds at least ``spp`` eye samples (LuxCore's own halt compares
    the *average* with its target, so a pixel may hold one fewer), or, for the light tracer, whose
    samples are not a pixel's, until the average does."""
    cam = data["camera"]
    w, h = int(cam["width"]), int(cam["height"])
    light_only = config.get("renderengine.type") == "LIGHTCPU"
    cfg = {"film.width": w, "film.height": h, "film.outputs.0.type": "RGB", "film.outputs.0.filename": "rgb.exr",
           "film.outputs.1.type": "SAMPLECOUNT", "film.outputs.1.filename": "count.exr",
           "renderengine.seed": int(seed) % (2 ** 31 - 1) + 1, **config}
    if light_only:
        cfg["batch.haltspp"] = int(spp)
    rc = lux.RenderConfig(_props(lux, cfg), scene)
    session = lux.RenderSession(rc)
    count = np.zeros((h, w, 1), np.uint32)
    t0 = time.perf_counter()
    session.Start()
    while not session.HasDone():
        time.sleep(0.0005)
        session.UpdateStats()              # (merges the render thread's film; LuxCore's halt test runs here)
        if not light_only:
            session.GetFilm().GetOutputUInt(lux.FilmOutputType.SAMPLECOUNT, count)
            if count.min() >= spp:
                break
    session.Stop()
    seconds = time.perf_counter() - t0
    film = session.GetFilm()
    rgb = np.zeros((h, w, 3), np.float32)
    film.GetOutputFloat(lux.FilmOutputType.RGB, rgb)
    film.GetOutputUInt(lux.FilmOutputType.SAMPLECOUNT, count)
    stats = session.GetStats()
    total = stats.Get("stats.renderengine.total.samplecount").GetFloat() / (w * h)
    # LuxCore's film rows run bottom to top
    np.savez(output, rgb=rgb[::-1], count=count[::-1, :, 0])
    if light_only:
        return {"seconds": seconds, "spp_mean": total, "spp_min": int(spp), "spp_max": int(spp), "light_tracing": True}
    return {"seconds": seconds, "spp_mean": float(count.mean()), "spp_min": int(count.min()),
            "spp_max": int(count.max())}


def main():
    import pyluxcore as lux
    lux.Init(lambda msg: None)                         # (LuxCore's log stays out of the protocol)
    cache_key, scene = None, None
    for line in sys.stdin:
        if not line.strip():
            continue
        try:
            req = json.loads(line)
            overrides = req.get("materials", {})
            key = json.dumps([req["scene"], req["meshes"], overrides], sort_keys=True)
            if key != cache_key:
                scene = lux.Scene()
                scene.Parse(_props(lux, scene_properties(req["scene"], req["meshes"], overrides)))
                cache_key = key
            reply = {"ok": True, "version": lux.Version(),
                     **render(lux, scene, req["scene"], req["spp"], req["seed"], req.get("config", {}), req["output"])}
        except Exception as e:  # noqa: BLE001 - every failure goes back as one line
            reply = {"error": f"{type(e).__name__}: {e}"}
        sys.stdout.write(_MARK + json.dumps(reply) + "\n")
        sys.stdout.flush()
    sys.stdout.flush()
    os._exit(0)        # (pyluxcore's threads crash an orderly interpreter shutdown: leave at once)


if __name__ == "__main__":
    main()
