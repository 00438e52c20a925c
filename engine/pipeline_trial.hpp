#pragma once
// Pipeline::timed's choice between the pair kernel and the gather pipelined over the blocks and
// the two one after the other (SimulationConfig::pipeline). Both end in the same state bitwise;
// only the speed differs, and which way is faster depends on the machine and its load. At the
// first passes and every kRetrialPasses after, kTrialPasses passes alternate between the two
// ways; the way whose passes took less wall time in all is kept until the next trial.
#include <cstdint>

namespace dem {

class PipelineTrial {
 public:
  static constexpr std::uint64_t kTrialPasses = 16;  // 8 each way, alternated
  static constexpr std::uint64_t kRetrialPasses = 4096;

  // Whether the coming pass is to run pipelined.
  bool next() const { return trialling() ? pass_ % kRetrialPasses % 2 == 0 : pipelined_; }
  // Whether the coming pass is one of a trial's (only those need timing).
  bool trialling() const { return pass_ % kRetrialPasses < kTrialPasses; }
  // The pass just run took `seconds` of wall time, pipelined or not (outside a trial the time is
  // not looked at: any value).
  void record(bool pipelined, double seconds) {
    const std::uint64_t k = pass_ % kRetrialPasses;
    if (k < kTrialPasses) {
      seconds_[pipelined ? 1 : 0] += seconds;
      if (k + 1 == kTrialPasses) {
        pipelined_ = seconds_[1] <= seconds_[0];
        seconds_[0] = seconds_[1] = 0.0;
      }
    }
    ++pass_;
  }
  bool chosen() const { return pipelined_; }  // the last trial's choice (pipelined before any)

 private:
  std::uint64_t pass_ = 0;
  double seconds_[2] = {0.0, 0.0};  // this trial's passes: one after the other, pipelined
  bool pipelined_ = true;
};

}  // namespace dem
