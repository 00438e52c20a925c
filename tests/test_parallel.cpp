// The fixed-block loops of engine/parallel.hpp: what runs, how often, in what order.
#include <gtest/gtest.h>
#include <oneapi/tbb/global_control.h>
#include <oneapi/tbb/task_arena.h>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <random>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "engine/parallel.hpp"
#include "engine/pipeline_trial.hpp"

namespace dem {
namespace {

// Each block's first and then counted, and each then checked against what the firsts it needs
// wrote: every block up to its own (the gather reads what their kernels wrote), or with a reach,
// every block from its reach up to its own. The firsts write plain (not atomic) values, so a
// then that the loop does not order after them reads a stale value (and is a data race a
// thread sanitizer reports).
struct PipelineLog {
  explicit PipelineLog(std::size_t nb) : first(nb), then(nb), wrote(nb, 0), early(nb) {}
  std::vector<std::atomic<int>> first, then;
  std::vector<int> wrote;                // first(b) sets wrote[b] = b + 1
  std::vector<std::atomic<bool>> early;  // a then that started before a first it needs
};

void run_pipeline(std::size_t n, std::size_t block, int workers, TwoPassOrder order,
                  PipelineLog& log, const std::vector<std::uint32_t>* reach = nullptr) {
  for_blocks_two_passes(
      n, block, workers, order,
      [&](std::size_t b, std::size_t p0, std::size_t p1) {
        EXPECT_EQ(p0, b * block);
        EXPECT_EQ(p1, std::min(n, p0 + block));
        volatile double spin = 0.0;  // blocks of uneven cost, so that the workers interleave
        for (std::size_t k = 0; k < 2000 * (1 + b % 5); ++k) spin = spin + 1.0;
        log.wrote[b] = int(b) + 1;
        log.first[b].fetch_add(1, std::memory_order_relaxed);
      },
      [&](std::size_t b, std::size_t, std::size_t) {
        for (std::size_t a = reach ? (*reach)[b] : 0; a <= b; ++a)
          if (log.wrote[a] != int(a) + 1) log.early[b] = true;
        log.then[b].fetch_add(1, std::memory_order_relaxed);
      },
      reach ? reach->data() : nullptr);
}

const char* order_name(TwoPassOrder order) {
  return order == TwoPassOrder::regions ? "regions" : "overlapped";
}

TEST(Pipeline, EveryBlockOnceAndEachThenAfterTheFirstsItNeeds) {
  const tbb::global_control allow(tbb::global_control::max_allowed_parallelism, 8);
  for (const TwoPassOrder order : {TwoPassOrder::regions, TwoPassOrder::overlapped})
    for (const int workers : {1, 2, 3, 7}) {
      tbb::task_arena arena(workers);
      for (const std::size_t n : {std::size_t(1), std::size_t(64), std::size_t(1000)}) {
        const std::size_t block = 16, nb = block_count(n, block);
        // uneven reaches: every block below, none, or a few (as the engine's lists give)
        std::vector<std::uint32_t> reach(nb);
        std::mt19937 rng(std::uint32_t(n + 7 * std::size_t(workers)));
        for (std::size_t b = 0; b < nb; ++b) {
          const std::size_t kind = b % 3, below = std::uniform_int_distribution<std::size_t>(
                                              0, std::min<std::size_t>(b, 4))(rng);
          reach[b] = std::uint32_t(kind == 0 ? 0 : kind == 1 ? b : b - below);
        }
        for (const bool with_reach : {false, true}) {
          PipelineLog log(nb);
          arena.execute(
              [&] { run_pipeline(n, block, workers, order, log, with_reach ? &reach : nullptr); });
          for (std::size_t b = 0; b < nb; ++b) {
            SCOPED_TRACE(std::string(order_name(order)) + ", " + std::to_string(workers) +
                         " workers, block " + std::to_string(b) + (with_reach ? ", reach" : ""));
            EXPECT_EQ(log.first[b].load(), 1);
            EXPECT_EQ(log.then[b].load(), 1);
            EXPECT_FALSE(log.early[b].load());
          }
        }
      }
    }
}

TEST(Pipeline, OneWorkerRunsThePlainPassesInBlockOrder) {
  // overlapped: every first, then every then; regions: each block's first and then; ascending.
  tbb::task_arena arena(1);
  using Calls = std::vector<std::pair<char, std::size_t>>;
  for (const TwoPassOrder order : {TwoPassOrder::overlapped, TwoPassOrder::regions}) {
    Calls calls;
    arena.execute([&] {
      for_blocks_two_passes(
          50, 16, 1, order,
          [&](std::size_t b, std::size_t, std::size_t) { calls.emplace_back('f', b); },
          [&](std::size_t b, std::size_t, std::size_t) { calls.emplace_back('t', b); });
    });
    const Calls want =
        order == TwoPassOrder::overlapped
            ? Calls{{'f', 0}, {'f', 1}, {'f', 2}, {'f', 3}, {'t', 0}, {'t', 1}, {'t', 2}, {'t', 3}}
            : Calls{{'f', 0}, {'t', 0}, {'f', 1}, {'t', 1}, {'f', 2}, {'t', 2}, {'f', 3}, {'t', 3}};
    EXPECT_EQ(calls, want) << order_name(order);
  }
}

TEST(Pipeline, AFailingBlockStopsTheOthersAndIsRethrown) {
  // A worker waiting for a first that will never be done must not wait forever; no then runs
  // that needs the failed block's first (without a reach: none past it; with each block's then
  // needing the block below and its own, neither 3's nor 4's).
  const tbb::global_control allow(tbb::global_control::max_allowed_parallelism, 8);
  constexpr std::size_t kBlocks = 40;
  std::vector<std::uint32_t> reach(kBlocks);
  for (std::size_t b = 0; b < kBlocks; ++b) reach[b] = std::uint32_t(b == 0 ? 0 : b - 1);
  for (const TwoPassOrder order : {TwoPassOrder::regions, TwoPassOrder::overlapped})
    for (const bool with_reach : {false, true})
      for (const int workers : {1, 2, 4}) {
        SCOPED_TRACE(std::string(order_name(order)) + ", " + std::to_string(workers) + " workers" +
                     (with_reach ? ", reach" : ""));
        tbb::task_arena arena(workers);
        std::atomic<int> thens{0};
        auto failing = [&] {
          for_blocks_two_passes(
              16 * kBlocks, 16, workers, order,
              [&](std::size_t b, std::size_t, std::size_t) {
                if (b == 3) throw std::runtime_error("block 3 failed");
              },
              [&](std::size_t b, std::size_t, std::size_t) {
                if (with_reach) {
                  EXPECT_TRUE(b != 3 && b != 4) << "then " << b;
                } else {
                  EXPECT_LT(b, 3u) << "then " << b;
                }
                thens.fetch_add(1);
              },
              with_reach ? reach.data() : nullptr);
        };
        EXPECT_THROW(arena.execute(failing), std::runtime_error);
        if (!with_reach) {
          EXPECT_LE(thens.load(), 3);
        }
      }
}

TEST(PipelineTrial, AlternatesAtEachTrialThenKeepsTheFasterWay) {
  // At the first kTrialPasses passes and every kRetrialPasses after: pipelined, then not, in
  // turn; between trials the way whose trial passes took less time in all.
  for (const bool pipelined_faster : {true, false}) {
    PipelineTrial trial;
    for (std::uint64_t k = 0; k < 2 * PipelineTrial::kRetrialPasses; ++k) {
      const std::uint64_t in_cycle = k % PipelineTrial::kRetrialPasses;
      ASSERT_EQ(trial.trialling(), in_cycle < PipelineTrial::kTrialPasses) << "pass " << k;
      const bool way = trial.next();
      if (in_cycle < PipelineTrial::kTrialPasses)
        ASSERT_EQ(way, in_cycle % 2 == 0) << "pass " << k;
      else
        ASSERT_EQ(way, pipelined_faster) << "pass " << k;
      // outside a trial the times are not looked at: the slower way's, to show it
      const bool faster = in_cycle < PipelineTrial::kTrialPasses ? way == pipelined_faster : false;
      trial.record(way, faster ? 1.0e-3 : 1.1e-3);
    }
    EXPECT_EQ(trial.chosen(), pipelined_faster);
  }
  PipelineTrial slower_later;  // a new trial changes a former choice
  for (std::uint64_t k = 0; k < PipelineTrial::kRetrialPasses + PipelineTrial::kTrialPasses; ++k) {
    const bool way = slower_later.next();
    const bool second = k >= PipelineTrial::kRetrialPasses;
    slower_later.record(way, way != second ? 1.0e-3 : 2.0e-3);  // pipelined faster, then not
  }
  EXPECT_FALSE(slower_later.chosen());
}

}  // namespace
}  // namespace dem
