#!/usr/bin/env bash
# The native build (build/, -march=native: AVX-512 batches of 8) and the portable one
# (build-portable/, DEM_NATIVE=OFF: SSE2 batches of 2) must end a run in the same state bitwise:
# the same operations in the same order, no floating-point contraction (CMakeLists.txt). Two runs
# on the tiny test bed: the benchmark's step with a rock pushed in (the peers' model: the state
# digest), and one impact of the paper's model (deformability stiffness, local damping, the
# facet rule; every result but the wall-clock fields). Exits non-zero on any difference.
# Usage: bash scripts/portable_check.sh   (after the release build; builds build-portable)
set -euo pipefail
cd "$(dirname "$0")/.."
native=build/app/dem
[[ -x $native ]] || { echo "portable_check: build the release preset first" >&2; exit 2; }
cmake -S . -B build-portable -DCMAKE_BUILD_TYPE=Release -DDEM_NATIVE=OFF -DDEM_BUILD_TESTS=OFF \
  -DDEM_BUILD_BENCH=OFF -DDEM_MPI=OFF >/dev/null
cmake --build build-portable -j"$(nproc)" --target dem >/dev/null
portable=build-portable/app/dem
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
$native prepare tests/cases/tiny_bed.toml --cache "$work/cache" >/dev/null 2>&1
bed=$(ls "$work"/cache/tiny-*.ckpt)
digest() {
  "$1" bench --bed "$bed" --steps 1000 --warmup 0 --threads 2 --rock --rock-radius 0.05 \
    --rock-speed 5 --json 2>/dev/null | grep -o '"state_digest": "[0-9a-f]*"'
}
impact() {
  "$1" run tests/cases/tiny_single.toml --quiet --no-figures --threads 2 --bed "$bed" \
    --out "$work/$2" >/dev/null 2>&1
  grep -v -e '^wall_s' -e '^phases_s' "$work/$2/centre-H2/impact_1.toml"  # (wall-clock lines)
}
status=0
a=$(digest $native) b=$(digest $portable)
echo "bench with the rock: native $a, portable $b"
[[ -n $a && $a == "$b" ]] || { echo "portable_check: the bench states differ" >&2; status=1; }
if diff <(impact $native native) <(impact $portable portable) >"$work/diff"; then
  echo "one impact of the paper's model: the same results"
else
  echo "portable_check: the impact results differ:" >&2; cat "$work/diff" >&2; status=1
fi
exit $status
