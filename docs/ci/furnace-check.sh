#!/usr/bin/env bash
# Validate a renderer against a committed furnace baseline: the step a CI job runs on every push
# (docs/ci.md has the GitHub Actions workflow that calls it). Run it locally the same way:
#
#   FURNACE_RENDERER='cmd:./build/myrender {scene} --spp {spp} --seed {seed} -o {output}' \
#   FURNACE_BASELINE=furnace-baseline.json docs/ci/furnace-check.sh
#
# Environment: FURNACE_RENDERER (required), FURNACE_BASELINE (default furnace-baseline.json),
# FURNACE_SCENES (default: the baseline's scenes, read from it), FURNACE_ARGS (more options for
# furnace validate, e.g. '--independent-pixels --scene-format json'), FURNACE_OUT (where the
# summary, JUnit and report go; default furnace-out). Exit status: furnace's (0 nothing worse,
# 1 something worse or newly failing, 3 inconclusive, 2 bad input).
set -uo pipefail
: "${FURNACE_RENDERER:?set FURNACE_RENDERER to the renderer spec under test}"
BASELINE="${FURNACE_BASELINE:-furnace-baseline.json}"
OUT="${FURNACE_OUT:-furnace-out}"
if [ ! -f "$BASELINE" ]; then
    echo "furnace-check: no baseline $BASELINE; make one from a trusted run:" >&2
    echo "  furnace validate --renderer '...' --target-bias 0.007 && furnace baseline save latest -o $BASELINE" >&2
    exit 2
fi
mkdir -p "$OUT"
if [ -z "${FURNACE_SCENES:-}" ]; then
    FURNACE_SCENES=$(python -c "import json,sys; print(' '.join(sorted({c['scene'] for c in json.load(open(sys.argv[1]))['cases'].values()})))" "$BASELINE")
fi
# shellcheck disable=SC2086  # (scenes and extra arguments are word lists)
furnace validate --renderer "$FURNACE_RENDERER" --scenes $FURNACE_SCENES ${FURNACE_ARGS:-} \
    --store "$OUT/store" --no-progress --baseline "$BASELINE" \
    --markdown "$OUT/summary.md" --compare-junit "$OUT/compare.xml" --junit "$OUT/verdict.xml" --report "$OUT/report"
rc=$?
echo "furnace-check: exit $rc (summary: $OUT/summary.md, report: $OUT/report/index.html)"
exit $rc
