#!/usr/bin/env bash
# The runs whose JSON must not change under a refactor (issue 23): suite, validate (our tracer,
# Mitsuba LLVM, a cmd: renderer, a python: one that reports images only), bench (fixed spp
# ladder), stress and diagnose, each in a fresh
# store under OUT. Compare two such folders with benchmarks/same_json.py.
#   benchmarks/json_identity.sh OUT        (with the furnace under test on PATH)
# RESUME_FROM=DIR: each run resumes (--resume latest) a copy of DIR's store instead: every batch,
# timing batches included, is the stored one, so a renderer planned by its timing plans the same
# and its verdict must come out identical (the bench, which stores no batches, is left out).
set -uo pipefail
out=${1:?usage: json_identity.sh OUT}
mkdir -p "$out"
here=$(cd "$(dirname "$0")" && pwd)
# the cmd: renderer's template is part of its case names and seeds: one path for every tree
mkdir -p /tmp/furnace-identity && cp "$here/exr_renderer.py" /tmp/furnace-identity/exr_renderer.py
export DRJIT_LIBLLVM_PATH=${DRJIT_LIBLLVM_PATH:-/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1}
run() {
    name=$1; shift
    extra=()
    if [ -n "${RESUME_FROM:-}" ]; then
        [ "$name" = bench ] && return
        rm -rf "$out/store-$name" && cp -r "$RESUME_FROM/store-$name" "$out/store-$name"
        extra=(--resume latest)
    fi
    /usr/bin/time -f "$name %e s" "$@" "${extra[@]}" --store "$out/store-$name" --no-progress --json "$out/$name.json" \
        > "$out/$name.txt" 2>> "$out/times.txt"; echo "$name rc $?" >> "$out/times.txt"
}
run suite furnace suite
run validate-brdf furnace validate --renderer reference:brdf
run validate-mitsuba furnace validate --renderer mitsuba --mitsuba-variant llvm_ad_rgb
run validate-cmd furnace validate --renderer 'cmd:python /tmp/furnace-identity/exr_renderer.py {scene} {spp} {seed} {output}' \
    --scene-format json --independent-pixels --scenes closed-furnace-0.5 sphere-light-plane mirror-furnace
# a renderer that reports images only and does not declare independent pixels: planned from its
# pilot's pixels guarded by its image means, its first batches low, its precision round and
# Stein's test (our tracer as a function)
PYTHONPATH="${PYTHONPATH:-$here/..}" run validate-python furnace validate --renderer python:tests.fixtures.planted:correct \
    --scenes sphere-light-plane rect-lights-plane
run stress furnace stress --families scaled random-ends-lights
run diagnose furnace diagnose --renderer reference:broken:mis-ignores-pick --scene rect-lights-plane
run diagnose-mitsuba furnace diagnose --renderer 'mitsuba?variant=llvm_ad_rgb' --scene closed-furnace-0.5 --axes depth technique roulette
run bench furnace bench --spp 64 --rounds 3 --scenes closed-furnace-0.5 sphere-light-plane rect-lights-plane mirror-furnace
cat "$out/times.txt"
