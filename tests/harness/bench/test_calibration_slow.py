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
