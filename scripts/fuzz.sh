#!/usr/bin/env bash
# Builds the libFuzzer targets with clang (ASan + UBSan) and runs each for a bounded time on the
# corpus kept in fuzz/corpus/ (new inputs go to a scratch directory, not into the repository).
# A crash leaves its input in build-fuzz/crashes/: fix the bug and keep the input in
# fuzz/corpus/<target>/ as a regression case.   usage: scripts/fuzz.sh [seconds per target]
set -euo pipefail
cd "$(dirname "$0")/.."
SECONDS_EACH=${1:-60}
cmake -S . -B build-fuzz -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER=clang++ \
  -DDEM_FUZZ=ON -DDEM_BUILD_TESTS=OFF -DDEM_BUILD_BENCH=OFF > build-fuzz.log
cmake --build build-fuzz -j"$(nproc)" --target fuzz_case_file fuzz_checkpoint >> build-fuzz.log
mkdir -p build-fuzz/crashes
status=0
for t in case_file checkpoint; do
  scratch=$(mktemp -d)
  echo "fuzz_$t: ${SECONDS_EACH} s on fuzz/corpus/$t ($(ls fuzz/corpus/$t | wc -l) inputs)"
  if ! ASAN_OPTIONS=detect_leaks=0 ./build-fuzz/fuzz/fuzz_$t "$scratch" "fuzz/corpus/$t" \
      -max_total_time="$SECONDS_EACH" -timeout=20 -rss_limit_mb=4096 -print_final_stats=1 \
      -artifact_prefix=build-fuzz/crashes/$t- > "build-fuzz/fuzz_$t.log" 2>&1; then
    echo "fuzz_$t FAILED: see build-fuzz/fuzz_$t.log and build-fuzz/crashes/"; tail -40 "build-fuzz/fuzz_$t.log"
    status=1
  else
    grep -E "stat::number_of_executed_units|cov:" "build-fuzz/fuzz_$t.log" | tail -2
  fi
  rm -rf "$scratch"
done
exit $status
