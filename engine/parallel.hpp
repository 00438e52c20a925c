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
#include <cstdint>
#include <memory>
#include <thread>
#include <utility>
#include <vector>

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

// Two passes over the same fixed blocks: first(b, p0, p1) on every block, then(b, p0, p1) on
// block b once first has been done on the blocks [reach[b], b] (without reach, every block up
// to b). The caller's contract, both ways: then(b) reads what only those firsts write, and no
// first outside them reads or writes what then(b) writes (the gather of b drifts b's particles,
// which the kernel runs with pairs into b read); reach[b] <= b (a larger one is taken as b).
// Each call runs exactly once per block, on one thread; the results are those of every first,
// then every then. `workers` loops share the blocks: each takes the firsts of its
// own run of blocks (worker w from block w nb / workers up), as a parallel loop over the blocks
// would, then those the others have not reached (from the last block down); in one of two
// orders:
// - overlapped: every first before a worker's then; a worker with no first left takes the
//   thens of its own firsts' blocks (ascending, each once ready: their data is in its core's
//   cache), then helps with the others' (descending, from the last), so it does not wait at
//   the end of the first pass for another's last block;
// - regions: as overlapped, but after each first the worker also takes those of its own thens
//   that are ready, so a block is gathered soon after its first pass, on the core that ran it
//   (its records still in that core's cache).
// A worker with nothing ready waits (yields) for another's first: at the end of the first pass,
// or behind a slow block. Each worker runs isolated, so that a first or then that runs TBB work
// itself cannot have its thread take another worker of this loop while it waits. On one worker:
// every first, then every then (overlapped), or each block's first and then (regions).
enum class TwoPassOrder : std::uint8_t { overlapped, regions };

template <class First, class Then>
void for_blocks_two_passes(std::size_t n, std::size_t block, int workers, TwoPassOrder order,
                           First&& first, Then&& then, const std::uint32_t* reach = nullptr) {
  const std::size_t nb = block_count(n, block);
  auto range = [&](std::size_t b) { return std::pair{b * block, std::min(n, (b + 1) * block)}; };
  if (workers <= 1) {
    for (std::size_t b = 0; b < nb; ++b) {
      const auto [p0, p1] = range(b);
      first(b, p0, p1);
      if (order == TwoPassOrder::regions) then(b, p0, p1);
    }
    for (std::size_t b = 0; b < nb && order == TwoPassOrder::overlapped; ++b) {
      const auto [p0, p1] = range(b);
      then(b, p0, p1);
    }
    return;
  }
  // (value-initialised) done: the block's first done; first_taken, then_taken: claimed;
  // owner: the worker that ran its first, + 1 (0: none yet)
  const auto done = std::make_unique<std::atomic<bool>[]>(nb);
  const auto first_taken = std::make_unique<std::atomic<bool>[]>(nb);
  const auto then_taken = std::make_unique<std::atomic<bool>[]>(nb);
  const auto owner = std::make_unique<std::atomic<int>[]>(nb);
  std::atomic<std::size_t> ready{0};  // first done on [0, ready)
  std::atomic<bool> failed{false};
  auto advance = [&] {
    std::size_t r = ready.load(std::memory_order_acquire);
    while (r < nb && done[r].load(std::memory_order_acquire))
      if (ready.compare_exchange_weak(r, r + 1, std::memory_order_acq_rel)) ++r;
  };
  // the firsts then(g) needs done; the prefix done (ready) is skipped: checked once each
  auto is_ready = [&](std::size_t g) {
    const std::size_t prefix = ready.load(std::memory_order_acquire);
    if (prefix > g) return true;
    if (reach == nullptr) return false;
    for (std::size_t k = std::max<std::size_t>(std::min<std::size_t>(reach[g], g), prefix); k <= g;
         ++k)
      if (!done[k].load(std::memory_order_acquire)) return false;
    return true;
  };
  auto run_then = [&](std::size_t g) {  // unless another worker has taken it
    if (!then_taken[g].exchange(true, std::memory_order_acq_rel)) {
      const auto [p0, p1] = range(g);
      then(g, p0, p1);
    }
  };
  // then on block g once it is ready; false where another worker failed
  auto run_then_when_ready = [&](std::size_t g) {
    if (failed.load(std::memory_order_relaxed)) return false;
    if (then_taken[g].load(std::memory_order_relaxed)) return true;
    while (!is_ready(g)) {
      if (failed.load(std::memory_order_relaxed)) return false;
      advance();  // (a done first whose advance lost the race to an earlier block's)
      std::this_thread::yield();
    }
    run_then(g);
    return true;
  };
  auto claim = [&](std::size_t k) {
    return !first_taken[k].load(std::memory_order_relaxed) &&
           !first_taken[k].exchange(true, std::memory_order_acq_rel);
  };
  // The worker's next first, or nb: up its own run from its start while no one has taken the
  // next block, then what the others have left from the last block down (a run's tail, as a
  // parallel loop's steal of half a range takes it: each worker's blocks stay together).
  auto claim_first = [&](std::size_t& cursor, bool& own) {
    if (own) {
      if (cursor < nb && claim(cursor)) return cursor++;
      own = false, cursor = nb;
    }
    while (cursor > 0)
      if (claim(--cursor)) return cursor;
    return nb;
  };
  auto work = [&](int w) {
    std::size_t cursor = std::size_t(w) * nb / std::size_t(workers);
    bool own = true;
    std::vector<std::size_t> pending;  // regions: own firsts done, their thens not ready yet
    for (std::size_t k;
         !failed.load(std::memory_order_relaxed) && (k = claim_first(cursor, own)) < nb;) {
      owner[k].store(w + 1, std::memory_order_relaxed);
      const auto [p0, p1] = range(k);
      first(k, p0, p1);
      done[k].store(true, std::memory_order_release);
      advance();
      if (order == TwoPassOrder::overlapped) continue;
      pending.push_back(k);
      std::size_t kept = 0;
      for (const std::size_t g : pending)
        if (is_ready(g))
          run_then(g);  // (a worker past its firsts may have taken it to help)
        else
          pending[kept++] = g;
      pending.resize(kept);
    }
    for (std::size_t g = 0; g < nb; ++g)
      if (owner[g].load(std::memory_order_relaxed) == w + 1 && !run_then_when_ready(g)) return;
    for (std::size_t g = nb; g-- > 0;)
      if (!run_then_when_ready(g)) return;
  };
  tbb::parallel_for(
      0, workers,
      [&](int w) {
        tbb::this_task_arena::isolate([&] {
          try {
            work(w);
          } catch (...) {
            failed.store(true, std::memory_order_relaxed);  // the others stop waiting for a
                                                            // first that will not be done
            throw;
          }
        });
      },
      tbb::simple_partitioner());
}

}  // namespace dem
