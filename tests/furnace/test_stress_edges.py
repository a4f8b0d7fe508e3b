"""The stress run's new edges: near-delta lobes (and their closed forms), total internal
reflection, random numbers forced to the ends of [0, 1), the per-sample audit (non-finite,
negative, absurd samples with the pixel and seed of the first), and the cases they caught in our
tracer kept as tests."""
import json
import math
import warnings

import numpy as np
import pytest

import analytic_scenes as A
from analytic_scenes import closed_forms as cf
from estimators import EstimatorConfig, get_variant
from estimators import sampling as S
from estimators.compiled import compile_scene, light_selection
from estimators.config import ConfigError
from estimators.precision import precision
from estimators.render import SampleAudit, render_sums
from furnace.cli import main
from harness.batch import Batch, stack
from harness.stats import checks


# ------------------------------------------------------------- closed forms at the edges
@pytest.mark.parametrize("n", [1e3, 1e4, 1e5, 1e7])
def test_phong_albedo_is_one_at_normal_incidence_for_any_exponent(n):
    # a single Gauss-Legendre rule over [0, 1] gave A(1) = 0.253 at n = 1e5 (the lobe is 1e-5 wide)
    assert cf.phong_albedo(1.0, n)[0] == pytest.approx(1.0, abs=1e-9)


def test_phong_albedo_at_exponent_1000_matches_normal_frame_quadrature():
    # independent: integrate fr cos over wi about the normal, refined around the mirror direction
    n, mu = 1e3, 0.3
    r = np.array([-math.sqrt(1 - mu * mu), 0.0, mu])
    # in the lobe frame c = cos(angle to r) is within 0.2 rad of 1 for all mass above 1e-17
    x, w = np.polynomial.legendre.leggauss(400)
    a = 0.5 * 0.2 * (x + 1)                           # angle from r, 0 .. 0.2
    wa = 0.5 * 0.2 * w
    ph, wp = np.polynomial.legendre.leggauss(400)
    ph, wp = math.pi * (ph + 1), math.pi * wp
    Aa, P = np.meshgrid(a, ph, indexing="ij")
    t = np.array([r[2], 0.0, -r[0]])                 # a unit vector normal to r
    b = np.cross(r, t)
    wi = (np.cos(Aa)[..., None] * r + np.sin(Aa)[..., None] * (np.cos(P)[..., None] * t + np.sin(P)[..., None] * b))
    f = (n + 2) / (2 * math.pi) * np.cos(Aa) ** n * np.maximum(wi[..., 2], 0.0) * np.sin(Aa)
    brute = float(np.einsum("i,ij,j->", wa, f, wp))
    assert cf.phong_albedo(mu, n)[0] == pytest.approx(brute, rel=1e-6)


def test_near_delta_lobe_members_have_their_own_closed_forms():
    g = A.get("stress:ggx-alpha@0.0001")
    r = g.reference(g.scene(8, 8))
    assert r.mask.any() and np.all(r.value[r.mask] > 0.5) and np.all(r.value[r.mask] <= 1.0 + 1e-6)
    d = A.get("stress:dielectric-ior@1.5")
    cat = A.get("dielectric-furnace")
    np.testing.assert_allclose(d.reference(d.scene(8, 8)).value, cat.reference(cat.scene(8, 8)).value)


def test_the_ends_scenes_are_built_to_reach_past_their_tables():
    # the three-light pick table's running sum rounds below 1 (so u = 1 - 2^-53 is beyond it) ...
    C = compile_scene(A.get("stress:random-ends-lights@53").scene(4, 4))
    pmf, select = light_selection(C, "power")
    assert select and np.cumsum(pmf)[-1] < 1.0 and np.cumsum(pmf)[-1] <= 1.0 - 2.0 ** -53
    # ... and every light's closed form adds (no light shadows another from the plane)
    assert len(C.lights) == 3


# ------------------------------------------------------------- the injectable sampler
def test_forced_values_are_the_ends_of_each_dtype():
    assert S.forced_value(0, np.float64) == 0.0
    assert S.forced_value(53, np.float64) == 1.0 - 2.0 ** -53 < 1.0
    assert S.forced_value(53, np.float32) == np.float32(1.0 - 2.0 ** -24) < np.float32(1.0)
    assert S.forced_value(24, np.float32) == np.float32(1.0 - 2.0 ** -24)
    u = S.force_ends(np.random.default_rng(0).random(160_000), 53, np.random.default_rng(1))
    share = np.mean(u == 1.0 - 2.0 ** -53)
    assert abs(share - S.FORCED_FRACTION) < 5 * math.sqrt(S.FORCED_FRACTION / 160_000) and u.max() < 1.0


@pytest.mark.parametrize("bad", [-1, 54, 1.5, True])
def test_force_u_is_validated(bad):
    with pytest.raises(ConfigError, match="force_u"):
        EstimatorConfig(force_u=bad)


def test_uniform_hemisphere_at_u_zero_has_weight_zero_not_nan():
    # found by random-ends: u1 = 0 puts the direction on the horizon, where pdf = cos = 0; the
    # weight was 0 / 0 (a NaN that a later mask happened to drop, and a RuntimeWarning)
    from estimators import materials as M
    c = M.Component("lambertian", (0.5, 0.5, 0.5))
    wo = np.array([[0.0, 0.0, 1.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        wi, w, pdf, _ = M.sample(c, wo, np.zeros(1), np.full(1, 0.3), "uniform")
    assert np.all(np.isfinite(w)) and np.all(w == 0)


@pytest.mark.parametrize("scene,variant,dtype", [
    ("stress:random-ends-lights@53", "mis-power", "float64"),
    ("stress:random-ends-lights@0", "light", "float32"),
    ("stress:random-ends-lobes@0", "uniform", "float64"),
    ("stress:random-ends-lobes@24", "mis-balance", "float32"),
])
def test_forced_ends_keep_every_sample_finite_non_negative_and_quiet(scene, variant, dtype):
    e = A.get(scene)
    k = int(scene.rpartition("@")[2])
    cfg = get_variant(variant).replace(dtype=dtype, force_u=k)
    with warnings.catch_warnings():
        warnings.simplefilter("error")                 # no RuntimeWarning reaches the console either
        *_, audit, truncated, kernel = render_sums(e.scene(6, 6), cfg, 64, 3)
    assert audit.counts == {"nonfinite": 0, "negative": 0, "huge": 0}, audit.as_dict()


def test_an_edge_fault_shows_as_non_finite_samples_with_where_the_first_was():
    e = A.get("stress:random-ends-lights@53")
    cfg = get_variant("mis-power").replace(force_u=53, fault="pick-past-end")
    *_, audit, _, kernel = render_sums(e.scene(6, 6), cfg, 64, 3)
    assert kernel == "general" and audit.nonfinite > 0
    row, col, sample = audit.first["nonfinite"]
    assert 0 <= row < 6 and 0 <= col < 6 and 0 <= sample < 64
    # without the forced ends the same fault is invisible (u never reaches the table's end)
    *_, clean, _, _ = render_sums(e.scene(6, 6), get_variant("mis-power").replace(fault="pick-past-end"), 64, 3)
    assert clean.nonfinite == 0


# ------------------------------------------------------------- the audit and the range check
def test_sample_audit_counts_and_places_bad_samples():
    a = SampleAudit(threshold=1e6)
    L = np.ones((3, 8))
    L[1, 2] = -1e-3          # path 2: negative
    L[0, 5] = np.nan         # path 5: non-finite
    L[2, 6] = 1e7            # path 6: huge
    a.add(L, a=8, spp=4, width=3)                      # paths 8..15: pixels 2, 3 (4 spp each)
    assert a.counts == {"nonfinite": 1, "negative": 1, "huge": 1}
    assert a.first["negative"] == (0, 2, 2) and a.first["nonfinite"] == (1, 0, 1) and a.first["huge"] == (1, 0, 2)
    b = [Batch(mean=np.ones((2, 3, 3)), spp=4, seed=s, meta={"samples": a.as_dict()}) for s in (11, 12)]
    st = stack(b)
    assert st.audit["counts"]["negative"] == 2 and st.audit["first"]["negative"]["seed"] == 11


def _audit_by_masks(L, threshold, scale):
    """What the audit counts, sample by sample (its definition, without its shortcut)."""
    fin = np.isfinite(L).all(axis=0)
    with np.errstate(invalid="ignore"):
        return {"nonfinite": int((~fin).sum()), "negative": int((fin & (L < 0).any(axis=0)).sum()),
                "huge": int((fin & (L > threshold / scale).any(axis=0)).sum())}, fin


@pytest.mark.parametrize("threshold", [1e6, np.inf])
def test_the_audits_shortcut_counts_what_its_masks_count(threshold):
    # the audit first reads one minimum and one maximum per row and builds no masks where they are
    # clean: over arrays with no, one or several bad samples of each kind (NaN, +-inf, negative,
    # -0.0, huge, exactly the threshold), with one row or two scaled differently, its counts and
    # finite mask are the masks' own
    rng = np.random.default_rng(5)
    bad = [np.nan, np.inf, -np.inf, -1e-3, -0.0, 2e6, 1e6, 0.0]
    shortcut = 0
    for trial in range(400):
        rows = 1 + trial % 2
        scale = 1.0 if rows == 1 else np.array([[1.0], [4.0]])
        L = rng.random((rows, 64)).astype(np.float32 if trial % 3 else np.float64)
        for _ in range(rng.integers(0, 3)):
            L[rng.integers(rows), rng.integers(64)] = bad[rng.integers(len(bad))]
        a = SampleAudit(threshold)
        fin = a.add(L, a=0, spp=4, width=4, scale=scale)
        want, want_fin = _audit_by_masks(L, threshold, scale)
        assert a.counts == want, (trial, L)
        if fin is None:
            shortcut += 1
            assert want_fin.all() and want == dict.fromkeys(want, 0)
        else:
            assert (fin == want_fin).all()
    assert 100 < shortcut < 400                # both ways were taken


def test_sample_range_fails_on_negative_samples_but_only_reports_negative_pixels():
    r = checks.sample_range_check(3, 0, 1000, 1e12, first_negative={"seed": 1, "row": 0, "col": 1, "sample": 2})
    assert not r.passed and "3 of 1000 samples negative" in r.message and "seed 1" in r.message
    img = checks.sample_range_check(3, 0, 1000, 1e12, unit="pixel values", judge_negative=False)
    assert img.passed and "reported, not judged" in img.message
    assert not checks.sample_range_check(0, 1, 1000, 1e12).passed
    assert checks.sample_range_check(0, 0, 10, 1e12, nonfinite=10).skipped


# ------------------------------------------------------------- found by the families
def test_the_ray_epsilon_follows_the_scene_not_its_distance_from_the_origin():
    # found by translated@1e7 (general loop, float64: -11%): eps was 1e-7 x the largest coordinate,
    # i.e. 1 at 1e7, so every BSDF-sampled hit on a light nearer than 1 was skipped
    far = precision("float64", 4.4, 1e7)
    assert far.eps < 1e-5
    near = precision("float64", 4.4, 5.0)
    assert near.eps == pytest.approx(4.4e-7)
    assert precision("float64", 4.4e-4, 5e-4).eps == pytest.approx(4.4e-11)   # scaled by 1e-4: scales too


def test_the_general_loop_is_unbiased_far_from_the_origin():
    e = A.get("stress:translated@1e+07")
    sc = e.scene(8, 8)
    ref = e.reference(sc)
    N = 512
    s1, s2, *_ = render_sums(sc, get_variant("mis-power").replace(kernel="general"), N, 5)
    m, v = s1 / N, s2 / N - (s1 / N) ** 2
    rel = m[ref.mask].sum() / ref.value[ref.mask].sum() - 1
    se = math.sqrt(v[ref.mask].sum() / N) / ref.value[ref.mask].sum()
    assert abs(rel) < 4.5 * se and se < 0.02, (rel, se)            # the old epsilon gave -0.11


def test_stress_json_and_report_carry_the_families(tmp_path, capsys):
    j = tmp_path / "s.json"
    rc = main(["stress", "--families", "random-ends-lobes", "--store", str(tmp_path / "s"), "--no-progress",
               "--json", str(j), "--report", str(tmp_path / "r")])
    assert rc == 0, capsys.readouterr().out
    d = json.loads(j.read_text())
    fam = d["stress"][0]
    assert fam["family"] == "random-ends-lobes"
    assert all(m["samples"] > 0 and m["fractions"]["nonfinite"] == 0 for m in fam["members"])
    # forced uniforms: no closed form for the image mean, so only the sample checks judge, and the
    # plan gives each member the profile's fewest batches at its least spp (it planned 512 spp x
    # 24-32 batches for the skipped mean test before)
    from harness.suite.cases import PROFILES
    least = min(PROFILES["stress"].batch_choices)
    assert d["plans"] and all(p["set_by"] == "sample checks only" and p["batches"] == least
                              and p["spp"] == PROFILES["stress"].min_spp for p in d["plans"].values()), d["plans"]
    html = (tmp_path / "r" / "index.html").read_text()
    assert "Stress: the numerical edges" in html and (tmp_path / "r" / "stress-random-ends-lobes.png").exists()
