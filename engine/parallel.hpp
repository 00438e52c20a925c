#pragma once
// Fixed-size blocks over [0, n): the split never depends on the thread count, so per-block
// results combined in block order are the same for any number of threads.
#include <oneapi/tbb/blocked_range.h>
#include <oneapi/tbb/parallel_for.h>
#include <oneapi/tbb/partitioner.h>
#include <oneapi/tbb/task_arena.h>

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <memory>
#include <thread>
#include <utility>

namespace dem {

inline std::size_t block_count(std::size_t n, std::size_t block) {
  return (n + block - 1) / block;
}

template <class F>
void for_blocks(std::size_t n, std::size_t block, F&& f) {
  const std::size_t nb = block_count(n, block);
  tbb::parallel_for(
      tbb::blocked_range<std::size_t>(0, nb, 1),
      [&](const tbb::blocked_range<std::size_t>& r) {
        for (std::size_t b = r.begin(); b != r.end(); ++b)
          f(b, b * block, std::min(n, (b + 1) * block));
      },
      tbb::simple_partitioner());
}

// Two passes over the same fixed blocks, pipelined: first(b, p0, p1) on every block, then(b, p0,
// p1) on block b once first has been done on every block up to b (first's results for the
// blocks before b are what then reads). `workers` loops take the blocks in ascending order, each
// taking the next then whenever one is ready and the next first otherwise, so that a block is
// gathered soon after its own first pass, its data still in cache. Each call runs exactly once
// per block, on one thread; the results are those of every first, then every then. A worker
// with nothing ready waits (yields) for another's first: at the end of the pass, or behind a
// slow block. Each worker runs isolated, so that a first or then that runs TBB work itself
// cannot have its thread take another worker of this loop while it waits.
template <class First, class Then>
void for_blocks_pipelined(std::size_t n, std::size_t block, int workers, First&& first,
                          Then&& then) {
  const std::size_t nb = block_count(n, block);
  auto range = [&](std::size_t b) { return std::pair{b * block, std::min(n, (b + 1) * block)}; };
  if (workers <= 1) {
    for (std::size_t b = 0; b < nb; ++b) {
      const auto [p0, p1] = range(b);
      first(b, p0, p1);
      then(b, p0, p1);
    }
    return;
  }
  const auto done = std::make_unique<std::atomic<bool>[]>(nb);  // (value-initialised: false)
  std::atomic<std::size_t> next_first{0}, next_then{0},
      ready{0};  // ready: first done on [0, ready)
  std::atomic<bool> failed{false};
  auto advance = [&] {
    std::size_t r = ready.load(std::memory_order_acquire);
    while (r < nb && done[r].load(std::memory_order_acquire))
      if (ready.compare_exchange_weak(r, r + 1, std::memory_order_acq_rel)) ++r;
  };
  auto work = [&] {
    try {
      while (!failed.load(std::memory_order_relaxed)) {
        std::size_t g = next_then.load(std::memory_order_acquire);
        if (g >= nb) return;
        if (g < ready.load(std::memory_order_acquire)) {
          if (next_then.compare_exchange_strong(g, g + 1, std::memory_order_acq_rel)) {
            const auto [p0, p1] = range(g);
            then(g, p0, p1);
          }
          continue;
        }
        if (next_first.load(std::memory_order_relaxed) < nb) {
          const std::size_t k = next_first.fetch_add(1, std::memory_order_acq_rel);
          if (k < nb) {
            const auto [p0, p1] = range(k);
            first(k, p0, p1);
            done[k].store(true, std::memory_order_release);
            advance();
          }
          continue;
        }
        advance();  // (a done first whose advance lost the race to an earlier block's)
        std::this_thread::yield();  // every first taken: another worker is finishing one
      }
    } catch (...) {
      failed.store(true, std::memory_order_relaxed);  // the others stop waiting for a first
                                                      // that will not be done
      throw;
    }
  };
  tbb::parallel_for(
      0, workers, [&](int) { tbb::this_task_arena::isolate(work); }, tbb::simple_partitioner());
}

}  // namespace dem
