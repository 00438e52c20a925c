#!/usr/bin/env bash
# Times this engine and a peer code (LAMMPS or LIGGGHTS, Debian packages) on the SAME bed, one
# after the other, several times, and prints the ratio of each pair and their median.
#
#   bench/compare_peers.sh [--peer lmp|lig] [--reps 5] [--ranks 2] [--steps 1000] [--bed DATA]
#                          [--peers DIR] [--threads 2] [--kernel packed] [--rock]
#
# DIR holds the peers' input scripts (in.time.lmp, in.time, common.lig; default ../shared/peers).
# Without --bed the engine's benchmark bed is exported with `dem bench --write-data` first.
# With --rock both codes get the bed plus the 0.5 m rock 5 mm above the centre at -31.3 m/s
# (the engine pushes it kinematically; the peer integrates it: the first steps are alike).
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
dem=${DEM:-$here/build/app/dem}
peer=lmp reps=5 ranks=2 steps=1000 bed="" peers=$here/../shared/peers threads=2 kernel=packed rock=0
while [ $# -gt 0 ]; do
  case $1 in
    --peer) peer=$2; shift 2 ;;
    --reps) reps=$2; shift 2 ;;
    --ranks) ranks=$2; shift 2 ;;
    --steps) steps=$2; shift 2 ;;
    --bed) bed=$2; shift 2 ;;
    --peers) peers=$2; shift 2 ;;
    --threads) threads=$2; shift 2 ;;
    --kernel) kernel=$2; shift 2 ;;
    --rock) rock=1; shift ;;
    *) echo "unknown option $1" >&2; exit 2 ;;
  esac
done
command -v mpirun >/dev/null || { echo "needs mpirun (apt-get install openmpi-bin lammps liggghts)" >&2; exit 2; }
work=$(mktemp -d /tmp/dem-peers.XXXXXX)
cp "$peers"/in.time.lmp "$peers"/in.time "$peers"/common.lig "$work"/ 2>/dev/null || true
if [ -z "$bed" ]; then bed=$work/data.bed; "$dem" bench --write-data "$bed" >/dev/null; fi
cp "$bed" "$work/data.bed"
if [ $rock = 1 ]; then  # the peers integrate the rock from the data file; the engine pushes it
  python3 - "$work/data.bed" "$work/data.rock" <<'PY'
import math, sys
src, dst = sys.argv[1:]
L = open(src).read().split("\n")
ia = L.index(next(l for l in L if l.strip().startswith("Atoms")))
iv = L.index("Velocities") if "Velocities" in L else None
atoms = [l for l in L[ia + 2:(iv if iv else len(L))] if l.strip()]
P = [list(map(float, a.split()[:7])) for a in atoms]
R, M, xc, yc = 0.5, 1144.0, 2.5, 2.5
zs = max([p[6] + math.sqrt((R + p[2] / 2) ** 2 - (p[4] - xc) ** 2 - (p[5] - yc) ** 2) for p in P
          if (p[4] - xc) ** 2 + (p[5] - yc) ** 2 < (R + p[2] / 2) ** 2] + [0])
nid = int(max(p[0] for p in P)) + 1
out = []
for l in L:
    if l.strip().endswith("atoms"): l = "%d atoms" % (len(P) + 1)
    if l.strip().endswith("atom types"): l = "2 atom types"
    out.append(l)
rock = "%d 2 %.6f %.6f %.6f %.6f %.6f" % (nid, 2 * R, M / (4 / 3 * math.pi * R ** 3), xc, yc, zs + 0.005)
if len(atoms[0].split()) == 10: rock += " 0 0 0"  # same columns as the other atoms (image flags)
out.insert(ia + 2 + len(atoms), rock)
while out and not out[-1].strip(): out.pop()  # the rock's velocity right after the others
out.append("%d 0 0 -31.3 0 0 0" % nid)
open(dst, "w").write("\n".join(out) + "\n")
PY
fi
cd "$work"
data=data.bed; [ $rock = 1 ] && data=data.rock
if [ $peer = lig ] && [ $rock = 0 ]; then  # common.lig declares the rock's type too: a bed
  # exported by `dem bench --write-data` has one atom type; LIGGGHTS wants both declared
  sed -E 's/^([[:space:]]*)1 atom types/\12 atom types/' data.bed > data.lig
  data=data.lig
fi
nstyle=bin; [ $rock = 1 ] && [ $peer = lmp ] && nstyle=multi
ratios=()
for r in $(seq 1 "$reps"); do
  flags=(--bed data.bed --steps "$steps" --warmup 100 --threads "$threads" --kernel "$kernel" --json)
  [ $rock = 1 ] && flags+=(--rock)
  ours=$("$dem" bench "${flags[@]}" | python3 -c 'import json,sys; print(json.load(sys.stdin)["ms_per_step"])')
  if [ $peer = lmp ]; then exe=lmp; inp=in.time.lmp; else exe=liggghts; inp=in.time; fi
  mpirun --allow-run-as-root -np "$ranks" $exe -in $inp -var data $data -var nstep "$steps" -var nwarm 100 \
    -var nstyle $nstyle -log log.$r >out.$r 2>&1
  theirs=$(python3 - out.$r "$steps" <<'PY'
import re, sys
loops = re.findall(r"Loop time of ([0-9.eE+-]+) on \d+ procs for (\d+) steps", open(sys.argv[1]).read())
t, n = loops[-1]; print(1e3 * float(t) / int(n))
PY
)
  ratio=$(python3 -c "print($theirs / $ours)")
  ratios+=("$ratio")
  printf 'rep %d: dem %.3f ms/step (%d threads)   %s %.3f ms/step (%d ranks, %s)   ratio %.2f\n' \
    "$r" "$ours" "$threads" "$peer" "$theirs" "$ranks" "$nstyle" "$ratio"
done
python3 -c "import statistics,sys; print('median ratio (%s / dem): %.2f' % (sys.argv[1], statistics.median(map(float, sys.argv[2:]))))" "$peer" "${ratios[@]}"
rm -rf "$work"
