#pragma once
// SIGINT / SIGTERM turn into a stop request that long runs poll between steps: they stop after
// saving what is finished. The flag is the one piece of process-wide state a signal handler
// needs; it lives only while a StopOnSignal object does.
#include <atomic>

namespace dem::app {

class StopOnSignal {
 public:
  StopOnSignal();
  ~StopOnSignal();
  StopOnSignal(const StopOnSignal&) = delete;
  StopOnSignal& operator=(const StopOnSignal&) = delete;
  const std::atomic<bool>* flag() const;
  int signal() const;  // the signal received, 0 if none
};

}  // namespace dem::app
