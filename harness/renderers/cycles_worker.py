"""Blender Cycles behind furnace's adapter protocol, run as its own process.

Started by :mod:`harness.renderers.cycles` with an interpreter that has ``bpy`` (Blender as a
Python module pins its own numpy, so it lives in its own environment). It reads one JSON request
per line on stdin -- ``{"scene": <furnace-scene JSON>, "meshes": [PLY path per object], "spp": N,
"seed": S, "options": {...}, "output": PATH}`` -- builds the scene in Cycles (cached while the scene
stays the same), renders it to a 32-bit linear OpenEXR at PATH and answers one JSON line: ``{"ok": true, "seconds": T}`` or
``{"error": "..."}``. Standard library and bpy only: no furnace import.
"""
import json
import math
import os
import struct
import sys
import time

# this file's directory holds furnace's cycles.py, which would hide Blender's own "cycles" add-on
_here = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != _here]

import bpy  # noqa: E402  (the interpreter must have it)

def _vec(a):
    return [float(x) for x in a]


def _sub(a, b):
    return [a[i] - b[i] for i in range(3)]


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _norm(a):
    n = math.sqrt(sum(x * x for x in a))
    return [x / n for x in a]


def _material(name, mat, emitter, opts):
    m = bpy.data.materials.new(name)
    m.use_nodes = True
    nt = m.node_tree
    for n in list(nt.nodes):
        nt.nodes.remove(n)
    out = nt.nodes.new("ShaderNodeOutputMaterial")

    def bsdf(mat):
        k = mat["kind"]
        if k == "lambertian":
            n = nt.nodes.new("ShaderNodeBsdfDiffuse")
            n.inputs["Color"].default_value = _vec(mat["albedo"]) + [1.0]
            n.inputs["Roughness"].default_value = 0.0
            return n
        if k == "mirror":
            n = nt.nodes.new("ShaderNodeBsdfGlossy")
            n.inputs["Color"].default_value = _vec(mat.get("reflectance", [1.0, 1.0, 1.0])) + [1.0]
            n.inputs["Roughness"].default_value = 0.0
            return n
        if k == "roughconductor":
            # Glossy BSDF, single-scattering GGX: alpha = roughness^2, F = 1 times the colour,
            # height-correlated Smith G (Cycles 4 and later); the adapter builds only scenes that
            # declare that shadowing (harness/suite/applicability.py)
            n = nt.nodes.new("ShaderNodeBsdfGlossy")
            n.distribution = str(opts.get("glossy_distribution", "GGX"))
            n.inputs["Color"].default_value = _vec(mat.get("reflectance", [1.0, 1.0, 1.0])) + [1.0]
            n.inputs["Roughness"].default_value = math.sqrt(float(mat["alpha"]))
            return n
        if k == "dielectric":
            n = nt.nodes.new("ShaderNodeBsdfGlass")
            n.inputs["Color"].default_value = [1.0, 1.0, 1.0, 1.0]
            n.inputs["Roughness"].default_value = 0.0
            n.inputs["IOR"].default_value = float(mat["ior"])
            return n
        if k == "mixture":
            comps, weights = mat["components"], [float(w) for w in mat["weights"]]
            node, total = bsdf(comps[0]), weights[0]
            for c, w in zip(comps[1:], weights[1:]):
                mix = nt.nodes.new("ShaderNodeMixShader")
                mix.inputs["Fac"].default_value = w / (total + w)
                nt.links.new(node.outputs[0], mix.inputs[1])
                nt.links.new(bsdf(c).outputs[0], mix.inputs[2])
                node, total = mix, total + w
            return node
        if k == "black":
            n = nt.nodes.new("ShaderNodeBsdfDiffuse")
            n.inputs["Color"].default_value = [0.0, 0.0, 0.0, 1.0]
            return n
        raise ValueError(f"no Cycles material for {k}")

    surface = bsdf(mat)
    if emitter is not None:
        em = nt.nodes.new("ShaderNodeEmission")
        em.inputs["Color"].default_value = _vec(emitter["radiance"]) + [1.0]
        em.inputs["Strength"].default_value = 1.0
        add = nt.nodes.new("ShaderNodeAddShader")
        nt.links.new(surface.outputs[0], add.inputs[0])
        nt.links.new(em.outputs[0], add.inputs[1])
        surface = add
    nt.links.new(surface.outputs[0], out.inputs["Surface"])
    return m


def _read_ply(path):
    """The binary little-endian triangle PLY that furnace writes (analytic_scenes/mesh.py)."""
    with open(path, "rb") as fh:
        data = fh.read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    head = data[:end].decode("ascii").split("\n")
    nv = int(next(x for x in head if x.startswith("element vertex")).split()[-1])
    nf = int(next(x for x in head if x.startswith("element face")).split()[-1])
    flat = struct.unpack_from(f"<{3 * nv}f", data, end)
    verts = [flat[3 * i:3 * i + 3] for i in range(nv)]
    faces = [struct.unpack_from("<3i", data, end + 12 * nv + 13 * j + 1) for j in range(nf)]
    return verts, faces


def _mesh(name, shape, ply, smooth):
    """The shape's triangles as furnace meshed them (the same file a second renderer reads);
    spheres shaded flat or smooth as told, disks and rectangles flat."""
    me = bpy.data.meshes.new(name)
    verts, faces = _read_ply(ply)
    me.from_pydata(verts, [], faces)
    me.update()
    smooth = bool(smooth) and shape["kind"] == "sphere"
    for p in me.polygons:
        p.use_smooth = smooth
    return me


def build(data, meshes, opts):
    # every datablock of the last scene removed (not a second factory reset: that unloads Cycles)
    for coll in (bpy.data.objects, bpy.data.meshes, bpy.data.materials, bpy.data.cameras, bpy.data.lights,
                 bpy.data.worlds):
        for x in list(coll):
            coll.remove(x)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    cam = data["camera"]
    W, H = int(cam["width"]), int(cam["height"])
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = W, H, 100
    cd = bpy.data.cameras.new("camera")
    cd.sensor_fit = "VERTICAL"
    cd.angle_y = math.radians(float(cam["fov"]))
    cd.clip_start, cd.clip_end = float(opts.get("clip_start", 1e-3)), float(opts.get("clip_end", 1e5))
    co = bpy.data.objects.new("camera", cd)
    scene.collection.objects.link(co)
    scene.camera = co
    import mathutils
    o, t, up = _vec(cam["origin"]), _vec(cam["target"]), _vec(cam["up"])
    fwd = _norm(_sub(t, o))
    right = _norm(_cross(fwd, up))
    upv = _cross(right, fwd)
    m = mathutils.Matrix(((right[0], upv[0], -fwd[0], o[0]), (right[1], upv[1], -fwd[1], o[1]),
                          (right[2], upv[2], -fwd[2], o[2]), (0.0, 0.0, 0.0, 1.0)))
    co.matrix_world = m
    world = bpy.data.worlds.new("world")
    world.use_nodes = True
    bg = world.node_tree.nodes.get("Background")
    env = data.get("environment")
    bg.inputs["Color"].default_value = (_vec(env["radiance"]) if env else [0.0, 0.0, 0.0]) + [1.0]
    bg.inputs["Strength"].default_value = 1.0
    scene.world = world
    smooth = opts.get("shading", "smooth") == "smooth"
    for i, obj in enumerate(data["objects"]):
        me = _mesh(f"shape{i}", obj["shape"], meshes[i], smooth)
        me.materials.append(_material(f"mat{i}", obj["material"], obj.get("emitter"), opts))
        ob = bpy.data.objects.new(f"object{i}", me)
        scene.collection.objects.link(ob)
    for i, pl in enumerate(data.get("point_lights") or []):
        # Cycles (scene/light.cpp): a normalised point light of radius 0 has radiant intensity
        # strength / (4 pi), strength = colour x power (blender/light.cpp); so power 4 pi max(I)
        # and colour I / max(I)
        inten = _vec(pl["intensity"])
        top = max(inten)
        ld = bpy.data.lights.new(f"point{i}", type="POINT")
        ld.energy = 4.0 * math.pi * top
        ld.color = [x / top for x in inten] if top > 0 else [0.0, 0.0, 0.0]
        ld.shadow_soft_size = 0.0
        if hasattr(ld, "use_soft_falloff"):
            ld.use_soft_falloff = False
        lo = bpy.data.objects.new(f"point{i}", ld)
        lo.location = _vec(pl["position"])
        scene.collection.objects.link(lo)
    return scene


def settings(scene, spp, seed, opts):
    c = scene.cycles
    c.device = "CPU"
    c.samples = int(spp)
    c.seed = int(seed)
    c.use_animated_seed = False
    c.use_adaptive_sampling = bool(opts.get("adaptive", False))
    if "adaptive_threshold" in opts:
        c.adaptive_threshold = float(opts["adaptive_threshold"])
    c.use_denoising = bool(opts.get("denoise", False))
    c.sample_clamp_direct = float(opts.get("clamp_direct", 0.0))
    c.sample_clamp_indirect = float(opts.get("clamp_indirect", 0.0))
    c.blur_glossy = float(opts.get("blur_glossy", 0.0))
    c.light_sampling_threshold = float(opts.get("light_threshold", 0.0))
    c.use_light_tree = bool(opts.get("light_tree", True))
    c.sampling_pattern = str(opts.get("sampling_pattern", "TABULATED_SOBOL"))
    n = int(opts.get("max_bounces", 1024))
    c.max_bounces = n
    for k in ("diffuse_bounces", "glossy_bounces", "transmission_bounces", "volume_bounces",
              "transparent_max_bounces"):
        setattr(c, k, int(opts.get(k, n)))
    c.min_light_bounces = 0
    c.caustics_reflective = bool(opts.get("caustics_reflective", True))
    c.caustics_refractive = bool(opts.get("caustics_refractive", True))
    c.pixel_filter_type = str(opts.get("pixel_filter_type", "BOX"))
    c.filter_width = float(opts.get("filter_width", 1.0))
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure = 0.0
    scene.view_settings.gamma = 1.0
    s = scene.render.image_settings
    s.file_format = "OPEN_EXR"
    s.color_depth = "32"
    s.color_mode = "RGB"


def main():
    # once: a factory start-up registers the add-ons (Cycles among them); a second one unloads Cycles
    bpy.ops.wm.read_factory_settings(use_empty=True)
    cache_key, scene = None, None
    for line in sys.stdin:
        if not line.strip():
            continue
        try:
            req = json.loads(line)
            opts = req.get("options", {})
            key = json.dumps([req["scene"], req["meshes"], opts.get("shading", "smooth"),
                              opts.get("glossy_distribution", "GGX")], sort_keys=True)
            if key != cache_key:
                scene, cache_key = build(req["scene"], req["meshes"], opts), key
            settings(scene, req["spp"], req["seed"], opts)
            scene.render.filepath = req["output"]
            t0 = time.perf_counter()
            bpy.ops.render.render(write_still=True)
            reply = {"ok": True, "seconds": time.perf_counter() - t0, "version": bpy.app.version_string}
        except Exception as e:  # noqa: BLE001 - every failure goes back as one line
            reply = {"error": f"{type(e).__name__}: {e}"}
        sys.stdout.write("FURNACE-CYCLES " + json.dumps(reply) + "\n")   # (Blender prints to stdout too)
        sys.stdout.flush()


if __name__ == "__main__":
    main()
