#!/usr/bin/env bash
# The runs behind docs/PERFORMANCE.md's "Current figures" tables, in one go on an idle machine:
#   bench/current_figures.sh DATA_BED [ROUNDS]
# (DATA_BED: the peers' bed, `zcat ../shared/peers/data.bed.gz > data.bed`.) Prints one line per
# run: kind, round, model / setting, then ms/step, pairs, rebuilds, partial rebuilds, prunes,
# peak RSS (MB), particles, state digest, the phases (s), the share of the machine's CPU time
# the hypervisor gave elsewhere while it ran (steal: over ~0.05 the machine is not the run's; a
# low share is not enough, docs/PERFORMANCE.md) and the pipeline mode / steps pipelined.
# Then the peer pairs (LAMMPS and LIGGGHTS, 2 ranks, compare_peers.sh). Take medians over the
# rounds: the machine drifts.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
dem=${DEM:-$here/build/app/dem}
bed=${1:?usage: bench/current_figures.sh DATA_BED [ROUNDS]}
rounds=${2:-3}
grep -m1 'model name' /proc/cpuinfo
git -C "$here" log --oneline -1
date -u
line() {
  python3 -c 'import json, sys
d = json.load(sys.stdin)
print(d["ms_per_step"], d["pairs"], d["rebuilds"], d["partial_rebuilds"], d["prunes"],
      d["peak_rss_mb"], d["particles"], d["state_digest"],
      " ".join("%s=%.4f" % kv for kv in d["phases_s"].items()), "steal=%s" % json.dumps(d["steal_share"]),
      "pipeline=%s/%d" % (d["pipeline"], d["pipelined_steps"]))'
}
# One labelled line per run; a run that fails stops the script, naming it (no empty row).
row() {
  local label=$1 out
  shift
  out=$("$dem" bench --bed "$bed" "$@" --json | line) ||
    { echo "current_figures.sh: '$label' failed: dem bench --bed $bed $*" >&2; exit 1; }
  echo "$label $out"
}
for r in $(seq "$rounds"); do  # the models, bed and rock, all six in each round
  for m in peers paper lammps-validation; do
    for rock in "" --rock; do
      row "models r$r $m ${rock:-bed}" --steps 200 --warmup 20 --threads 2 --model "$m" $rock
    done
  done
done
for r in $(seq "$rounds"); do  # thread scaling per model, one or two threads first in turn
  threads=(1 2)                  # (the machine drifts within minutes: the order would bias it)
  ((r % 2 == 1)) || threads=(2 1)
  for m in peers paper lammps-validation; do
    for t in "${threads[@]}"; do
      row "threads r$r $m t$t" --steps 300 --warmup 20 --threads "$t" --model "$m"
    done
  done
done
for r in $(seq 2); do  # size: the bed and 4 x 4 copies of it (1,228,816 grains), the kernel
  order=(always never)  # and the gather pipelined over the blocks or one after the other (the
  ((r % 2 == 1)) || order=(never always)  # default, timed, picks one), in turn first
  for p in "${order[@]}"; do
    row "size r$r 77k $p" --steps 100 --warmup 300 --pipeline "$p"
    row "size r$r tile4 $p" --tile 4 --steps 100 --warmup 300 --pipeline "$p"
  done
done
"$here"/bench/compare_peers.sh --bed "$bed" --reps "$rounds" --steps 1000 2>&1 | tail -n $((rounds + 1))
"$here"/bench/compare_peers.sh --peer lig --bed "$bed" --reps "$rounds" --steps 1000 2>&1 |
  tail -n $((rounds + 1))
date -u
