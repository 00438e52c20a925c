#pragma once
// What the files of Simulation share, not part of its API: the phase timer, the histories a
// rebuild is handed, the worker threads of a step.
#include <oneapi/tbb/task_arena.h>

#include <chrono>
#include <vector>

#include "simulation.hpp"

namespace dem {

using Clock = std::chrono::steady_clock;
inline double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

struct Simulation::Histories {
  const std::vector<CarriedShear>& pairs;
  const std::vector<WallShear>& walls;
  const std::vector<BodyShear>& bodies;
};

// The worker threads of a step: an arena of the configured number, whatever the machine has.
struct Simulation::Workers {
  explicit Workers(int threads) : arena(threads) {}
  tbb::task_arena arena;
};

}  // namespace dem
