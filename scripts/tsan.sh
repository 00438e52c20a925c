#!/usr/bin/env bash
# ThreadSanitizer on the tests that run the threaded step: thread-count determinism, pruning,
# and checkpoint round trips with 2 threads. NOT usable with Debian's libtbb, which is not built
# with TSan: the happens-before edges of its scheduler are invisible, and every read of a
# captured variable in a parallel_for body is reported (docs/VALIDATION.md, "Threads and
# ThreadSanitizer"). Point CMake at a TSan-instrumented oneTBB (-DTBB_DIR=...) to use it.
set -euo pipefail
cd "$(dirname "$0")/.."
cmake --preset tsan > /dev/null
cmake --build build-tsan -j"$(nproc)" --target test_bed test_checkpoint
export TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1 suppressions=$PWD/scripts/tsan.supp"
./build-tsan/tests/test_bed --gtest_filter='Determinism.*:InnerList.*'
./build-tsan/tests/test_checkpoint --gtest_filter='Checkpoint.RoundTripContinuesBitwise'
