"""Is the t test calibrated at the batch count a non-normal verdict says it "needs"?

For batch means with skewness G1 the verdict asks for B = 100 G1^2 batches (|G1| / sqrt(B) <= 0.1).
This draws batch means with a lognormal per-render factor (mean 1) of the given skewness at that
B and measures how often the image-mean test (Johnson's skewness-corrected t, which the harness
uses from 24 batches on, and the plain t) rejects a correct renderer at alpha 1e-2, 1e-3 and 3e-4
(Holm thresholds of a few dozen rows).

    python benchmarks/needs_batches.py [RUNS]      (default 20000 per cell)
"""
import numpy as np
import math
import sys
from harness.stats.checks import _johnson_p
from harness.stats.distributions import t_sf
rng=np.random.default_rng(2)
def rate(sig,B,a,reps):
    F=np.exp(rng.normal(-sig**2/2,sig,(reps,B)))-1
    n = 0
    nt = 0
    for g in F:
        n+= _johnson_p(g,0.0)<=a
        x = g.mean()
        s = g.std(ddof=1)
        nt+= 2*t_sf(abs(x)/(s/math.sqrt(B)),B-1)<=a
    return n/reps, nt/reps
for sig in (0.3, 0.6):
    gam=(math.exp(sig**2)+2)*math.sqrt(math.exp(sig**2)-1)
    B=int(math.ceil(100*gam*gam))
    for a in (1e-2,1e-3,3e-4):
        r=rate(sig,B,a,int(sys.argv[1]) if len(sys.argv)>1 else 20000)
        print(f"sigma {sig} skew {gam:.2f} B {B} alpha {a:g}: johnson {r[0]:.2e} ({r[0]/a:.2f}x) plain t {r[1]:.2e} ({r[1]/a:.2f}x)")
