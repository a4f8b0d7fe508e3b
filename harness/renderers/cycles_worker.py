"""Blender Cycles behind furnace's adapter protocol, run as its own process.

Started by :mod:`harness.renderers.cycles` with an interpreter that has ``bpy`` (Blender as a
Python module pins its own numpy, so it lives in its own environment). It reads one JSON request
per line on stdin -- ``{"scene": <furnace-scene JSON>, "spp": N, "seed": S, "options": {...},
"output": PATH}`` -- builds the scene in Cycles (cached while the scene stays the same), renders
it to a 32-bit linear OpenEXR at PATH and answers one JSON line: ``{"ok": true, "seconds": T}`` or
``{"error": "..."}``. Standard library and bpy only: no furnace import.
"""
import json
import math
import os
import sys
import time

# this file's directory holds furnace's cycles.py, which would hide Blender's own "cycles" add-on
_here = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != _here]

import bpy  # noqa: E402  (the interpreter must have it)

SEGMENTS = 256          # UV sphere: segments around, rings = SEGMENTS / 2
DISK_SEGMENTS = 256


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


def _mesh(name, shape, smooth):
    import bmesh
    me = bpy.data.meshes.new(name)
    k = shape["kind"]
    if k == "sphere":
        bm = bmesh.new()
        bmesh.ops.create_uvsphere(bm, u_segments=SEGMENTS, v_segments=SEGMENTS // 2, radius=float(shape["radius"]))
        if shape.get("inward"):
            bmesh.ops.reverse_faces(bm, faces=bm.faces)
        bm.to_mesh(me)
        bm.free()
        c = _vec(shape["center"])
        for v in me.vertices:
            v.co = [v.co[i] + c[i] for i in range(3)]
    elif k == "rectangle":
        c, e0, e1 = _vec(shape["corner"]), _vec(shape["edge0"]), _vec(shape["edge1"])
        verts = [c, [c[i] + e0[i] for i in range(3)], [c[i] + e0[i] + e1[i] for i in range(3)],
                 [c[i] + e1[i] for i in range(3)]]
        me.from_pydata(verts, [], [(0, 1, 2, 3)])
        smooth = False
    elif k == "disk":
        c, n, r = _vec(shape["center"]), _norm(_vec(shape["normal"])), float(shape["radius"])
        a = [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0]
        t = _norm(_cross(n, a))
        b = _cross(n, t)
        verts = [c] + [[c[i] + r * (math.cos(2 * math.pi * j / DISK_SEGMENTS) * t[i]
                                    + math.sin(2 * math.pi * j / DISK_SEGMENTS) * b[i]) for i in range(3)]
                       for j in range(DISK_SEGMENTS)]
        faces = [(0, 1 + j, 1 + (j + 1) % DISK_SEGMENTS) for j in range(DISK_SEGMENTS)]
        me.from_pydata(verts, [], faces)
        smooth = False
    else:
        raise ValueError(f"no Cycles shape for {k}")
    me.update()
    for p in me.polygons:
        p.use_smooth = bool(smooth)
    return me


def build(data, opts):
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
        me = _mesh(f"shape{i}", obj["shape"], smooth)
        me.materials.append(_material(f"mat{i}", obj["material"], obj.get("emitter"), opts))
        ob = bpy.data.objects.new(f"object{i}", me)
        scene.collection.objects.link(ob)
    if data.get("point_lights"):
        raise ValueError("point lights are not built in Cycles (Blender's light power convention)")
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
            key = json.dumps([req["scene"], opts.get("shading", "smooth")], sort_keys=True)
            if key != cache_key:
                scene, cache_key = build(req["scene"], opts), key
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
