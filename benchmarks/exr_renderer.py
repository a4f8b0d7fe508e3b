"""Our tracer as an external command that writes only an EXR image (no per-sample moments):
what a ``cmd:`` renderer looks like to the harness.

    python benchmarks/exr_renderer.py SCENE.json SPP SEED OUT.exr [VARIANT]
"""
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from analytic_scenes.export import from_json  # noqa: E402
from harness.io.exr import write_exr  # noqa: E402
from harness.renderers.reference import ReferenceRenderer  # noqa: E402

if __name__ == "__main__":
    path, spp, seed, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    variant = sys.argv[5] if len(sys.argv) > 5 else "mis-power"
    scene = from_json(open(path).read())
    write_exr(out, ReferenceRenderer(variant).render(scene, spp, seed).mean)
