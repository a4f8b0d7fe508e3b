"""The bench's theory claims over many seeds: a correct tracer contradicts none of them in at
least 1 - alpha of benches (Bonferroni over the claims), and shows no error floor (Holm over
the mean-bias and RMSE-floor tests); a planted 10% variance error (gain
1.05) is contradicted in every seed. (Measured 2026-12-16: 0 of 20 benches with a false
contradiction over 9 claims each; gain 1.03, a 6% variance error, was caught in 19 of 20.)"""
import pytest

from harness.bench import BenchSettings, run_bench
from harness.renderers.spec import RendererSpec

pytestmark = pytest.mark.slow

SPECS = ("reference:uniform", "reference:brdf", "reference:light", "reference:mis-balance", "reference:mis-power")


def test_theory_claims_false_alarm_rate_and_power():
    seeds = range(20)
    alarms, caught, claims, floors = 0, 0, 0, 0
    for seed in seeds:
        specs = tuple(RendererSpec.parse(s) for s in SPECS + ("reference:mis-power?gain=1.05",))
        res = run_bench(BenchSettings(scenes=("open-furnace-diffuse", "sphere-light-plane"), specs=specs, budget=1,
                                      rounds=6, size=16, spp=256, seed=seed, mitsuba=False, workers=1))
        th = res["theory"]
        honest = [t for t in th if "gain" not in t["claim"]]
        claims = len(honest)
        alarms += any(t["result"] == "contradicts" for t in honest)
        ours = [r for r in res["scenes"][0]["contestants"] + res["scenes"][1]["contestants"]
                if "gain" not in r["renderer"]]
        floors += any(r["bias"]["significant"] or r["floor"]["significant"] for r in ours)
        caught += next(t for t in th if t["claim"].startswith("mis-power?gain=1.05"))["result"] == "contradicts"
    print(f"{claims} claims per bench; benches with a false contradiction: {alarms} of 20; "
          f"planted 1.05 gain (variance x 1.1025) caught in {caught} of 20; benches with a false error floor "
          f"(mean bias or RMSE floor) on a correct estimator: {floors} of 20")
    # P(Binomial(20, 0.01) > 2) = 0.001
    assert alarms <= 2
    assert floors <= 2
    assert caught == 20


def test_a_heavy_tailed_estimator_is_not_marked_and_a_small_bias_on_it_is():
    """Light sampling of the GGX furnace (a light sample that lands in the lobe's peak is a rare,
    large one) at small ladders, where the round means are skewed: the bench alone on it marks no
    bias or floor beyond its family's 1%, and a planted +1.5% (gain 1.015) at 64 spp is marked in
    most seeds. (Measured 2026-12-25 over 1000 seeds at 32 and at 64 spp: 8 and 6 marked, where
    the t test over 8 round means and the two-rung fit marked 14 and 12; the planted gain 169 of
    200, against their 74; docs/findings/bench-default.md.)"""
    def bench(spec, spp, seed):
        res = run_bench(BenchSettings(scenes=("ggx-furnace",), specs=(RendererSpec.parse(spec),), rounds=8, size=16,
                                      spp=spp, seed=seed, mitsuba=False, workers=1))
        c = res["scenes"][0]["contestants"][0]
        return c["bias"]["significant"] or c["floor"]["significant"]
    marked = sum(bench("reference:light", 32, seed) for seed in range(100))
    caught = sum(bench("reference:light?gain=1.015", 64, seed) for seed in range(40))
    print(f"ggx-furnace / light: marked in {marked} of 100 benches at 32 spp; gain 1.015 marked in {caught} of 40 "
          "at 64 spp")
    # P(Binomial(100, 0.01) > 4) = 0.003; at the measured power 0.845, P(Binomial(40, 0.845) < 26) < 0.001
    assert marked <= 4
    assert caught >= 26
