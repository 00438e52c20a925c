// The fixed-block loops of engine/parallel.hpp: what runs, how often, in what order.
#include <gtest/gtest.h>
#include <oneapi/tbb/global_control.h>
#include <oneapi/tbb/task_arena.h>

#include <algorithm>
#include <atomic>
#include <stdexcept>
#include <vector>

#include "engine/parallel.hpp"
#include "engine/pipeline_trial.hpp"

namespace dem {
namespace {

// Each block's first and then counted, and each then checked against the firsts done when it
// starts: every block up to its own must be done (the gather reads what their kernels wrote).
struct PipelineLog {
  explicit PipelineLog(std::size_t nb) : first(nb), then(nb), early(nb) {}
  std::vector<std::atomic<int>> first, then;
  std::vector<std::atomic<bool>> early;  // a then that started before a first it needs
};

void run_pipeline(std::size_t n, std::size_t block, int workers, PipelineLog& log) {
  for_blocks_pipelined(
      n, block, workers,
      [&](std::size_t b, std::size_t p0, std::size_t p1) {
        EXPECT_EQ(p0, b * block);
        EXPECT_EQ(p1, std::min(n, p0 + block));
        volatile double spin = 0.0;  // blocks of uneven cost, so that the workers interleave
        for (std::size_t k = 0; k < 2000 * (1 + b % 5); ++k) spin = spin + 1.0;
        log.first[b].fetch_add(1);
      },
      [&](std::size_t b, std::size_t, std::size_t) {
        for (std::size_t a = 0; a <= b; ++a)
          if (log.first[a].load() != 1) log.early[b] = true;
        log.then[b].fetch_add(1);
      });
}

TEST(Pipeline, EveryBlockOnceAndEachThenAfterTheFirstsUpToIt) {
  const tbb::global_control allow(tbb::global_control::max_allowed_parallelism, 8);
  for (const int workers : {1, 2, 3, 7}) {
    tbb::task_arena arena(workers);
    for (const std::size_t n : {std::size_t(1), std::size_t(64), std::size_t(1000)}) {
      const std::size_t block = 16, nb = block_count(n, block);
      PipelineLog log(nb);
      arena.execute([&] { run_pipeline(n, block, workers, log); });
      for (std::size_t b = 0; b < nb; ++b) {
        EXPECT_EQ(log.first[b].load(), 1) << workers << " workers, block " << b;
        EXPECT_EQ(log.then[b].load(), 1) << workers << " workers, block " << b;
        EXPECT_FALSE(log.early[b].load()) << workers << " workers, block " << b;
      }
    }
  }
}

TEST(Pipeline, AFailingBlockStopsTheOthersAndIsRethrown) {
  // A worker waiting for a first that will never be done must not wait forever.
  const tbb::global_control allow(tbb::global_control::max_allowed_parallelism, 8);
  for (const int workers : {1, 2, 4}) {
    tbb::task_arena arena(workers);
    std::atomic<int> thens{0};
    auto failing = [&] {
      for_blocks_pipelined(
          640, 16, workers,
          [&](std::size_t b, std::size_t, std::size_t) {
            if (b == 3) throw std::runtime_error("block 3 failed");
          },
          [&](std::size_t b, std::size_t, std::size_t) {
            EXPECT_LT(b, 3u);  // none past the failed block
            thens.fetch_add(1);
          });
    };
    EXPECT_THROW(arena.execute(failing), std::runtime_error) << workers << " workers";
    EXPECT_LE(thens.load(), 3) << workers << " workers";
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
