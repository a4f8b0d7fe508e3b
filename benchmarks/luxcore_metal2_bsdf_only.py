"""LuxCore finding 1's prediction tested: metal2 by BSDF sampling alone.

LuxCore samples an environment directly whatever its settings, so schlick-furnace's environment
is replaced by an emitting, non-reflecting sphere of radius 20 around the metal sphere (radiance 1
everywhere the metal or the camera sees: the same answer as the catalogue scene's, pixel for
pixel), whose triangles' direct light sampling can be switched off. Renders B batches with
direct_light_sampling off (BSDF sampling alone) and on (MIS), and prints each image mean's
relative error against schlick-furnace's closed form with its 99% interval, beside the
prediction of the missing cos(theta_h) for BSDF sampling alone (-2.55%: the closed form's quadrature
with the integrand times cos(theta_h); docs/findings/luxcore-1-metal2-sampling-weight.md).

    python benchmarks/luxcore_metal2_bsdf_only.py [--batches 24] [--spp 64]
"""
import argparse
import math
import sys

import numpy as np

import analytic_scenes as A
from analytic_scenes import model as M
from harness.renderers import make_renderer
from harness.stats.checks.mean import per_batch_relative
from harness.stats.distributions import t_isf


def enclosed(scene):
    wall = M.Object(M.Sphere((0.0, 0.0, 0.0), 20.0, inward=True), M.Black(), M.AreaEmitter((1.0, 1.0, 1.0)))
    return M.Scene(scene.camera, tuple(scene.objects) + (wall,), environment=None, point_lights=())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", type=int, default=24)
    ap.add_argument("--spp", type=int, default=64)
    a = ap.parse_args(argv)
    e = A.get("schlick-furnace")
    sc = e.scene(12, 12)
    ref = e.reference(sc)
    box = enclosed(sc)
    for dls in ("false", "true"):
        r = make_renderer(f"luxcore?direct_light_sampling={dls}")
        means = np.stack([np.asarray(r.render(box, a.spp, 1000 + i).mean) for i in range(a.batches)])
        g, _, _ = per_batch_relative(means, ref.value, ref.mask)
        m, se = float(g.mean()), float(g.std(ddof=1) / math.sqrt(len(g)))
        q = t_isf(0.005, len(g) - 1)
        what = "BSDF sampling alone (predicted -2.55%)" if dls == "false" else "MIS (the catalogue scene: -1.30%)"
        print(f"direct_light_sampling={dls}: {what}: {m:+.2%} [{m - q * se:+.2%}, {m + q * se:+.2%}] "
              f"({a.batches} x {a.spp} spp)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
