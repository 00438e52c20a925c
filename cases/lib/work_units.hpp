#pragma once
// The units of work of `dem run`, `dem study` and `dem calibrate`, for spreading them over
// processes (MPI ranks): preparing a bed, and one series (variant x series x drop height) of a
// case. A unit depends only on its key, and its results are the stored impacts (series.hpp), so
// whoever runs it, the run that assembles the results afterwards finds them stored and reuses
// them. A unit waits for another when it needs what the other stores first: its bed, or the
// impacts it shares with an earlier series (the first, centre impact of an "after O" series).
// Nothing here knows about MPI: the pool that hands the units out does (app/mpi_runtime.cpp).
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace dem::cases {

// What a process did for a series (added into the case's totals by the run that assembles it).
struct SeriesCounts {
  std::size_t impacts_run = 0, impacts_reused = 0, impacts_failed = 0;
  std::uint64_t steps = 0, particle_steps = 0;
  double wall_s = 0;  // where it ran
  SeriesCounts& operator+=(const SeriesCounts& o);
};

// A case run as another process can read it again: the case file and its --set overrides,
// and where its results go.
struct CaseRequest {
  std::string case_file;
  std::vector<std::string> overrides;
  std::string out_dir, store_dir, cache_dir, bed_file;
  int threads = 0;
};

struct WorkUnit {
  enum class Kind { bed, series };
  Kind kind = Kind::series;
  CaseRequest request;
  std::size_t job = 0;  // series: its index in the case's plan (series.hpp, plan order)
  std::string label;    // for progress lines: "tiny / centre-H2" or "bed tiny"
  std::string key;      // identifies the work (a series: its output directory and job)
  // Which to hand out first among the ready ones (longest first, so the last to finish is a
  // short one): the bound on its simulated seconds (impacts x (max_time + settle_time)), then
  // the drop height (the impact's energy: a higher drop takes longer to come to rest).
  double bound_s = 0, height_m = 0;

  std::string to_text() const;  // a TOML table: what travels to another process
  static WorkUnit from_text(const std::string& text);
};

struct UnitOutcome {
  bool ok = true;
  std::string message;  // why not ok
  SeriesCounts counts;
  std::string to_text() const;
  static UnitOutcome from_text(const std::string& text);
};

// The units of some case runs (plan_units, series.cpp) and who waits for whom: after[u] lists
// the units u needs finished first (always earlier ones).
struct UnitGraph {
  std::vector<WorkUnit> units;
  std::vector<std::vector<std::size_t>> after;
  std::vector<std::string> refused;  // requests whose case could not be read (their run says why)
};

// The units of these case runs, in the order one process would run them (series.cpp).
UnitGraph plan_units(const std::vector<CaseRequest>& requests);

// Dynamic assignment: hands out, of the units whose dependencies have finished, the one of
// highest priority (priority[u] > priority[v], compared as pairs), the lowest-numbered of equals.
// A unit that failed counts as finished for the ones that wait on it (they then do its part
// themselves, or fail with their own message).
class Scheduler {
 public:
  using Priority = std::pair<double, double>;
  explicit Scheduler(std::vector<std::vector<std::size_t>> after,
                     std::vector<Priority> priority = {});
  static std::vector<Priority> priorities_of(const std::vector<WorkUnit>& units);
  std::optional<std::size_t> take();
  void finish(std::size_t unit);
  bool all_finished() const { return finished_ == after_.size(); }
  std::size_t running() const { return running_; }

 private:
  std::vector<std::vector<std::size_t>> after_;
  std::vector<Priority> priority_;
  std::vector<int> state_;  // 0 waiting, 1 running, 2 finished
  std::size_t finished_ = 0, running_ = 0;
};

// Spreads units over processes. run() returns when every unit of the requests has been run
// somewhere (units already run by this pool are not run again); counts() tells the assembling
// run what was done for a series (nullptr: nothing, or it failed: the run does it itself).
class WorkPool {
 public:
  virtual ~WorkPool() = default;
  virtual void run(const std::vector<CaseRequest>& requests) = 0;
  virtual const SeriesCounts* counts(const std::string& unit_key) const = 0;
  // The command's stop request (a stop ends run() with Interrupted) and its verbosity.
  void watch(const std::atomic<bool>* stop, bool quiet) { stop_ = stop, quiet_ = quiet; }

 protected:
  const std::atomic<bool>* stop_ = nullptr;
  bool quiet_ = false;
};

std::string series_unit_key(const std::string& out_dir, std::size_t job);

// Runs one unit in this process (series.cpp). Never throws: a failure is the outcome's message
// (an Interrupted stop included, as "interrupted").
UnitOutcome run_unit(const WorkUnit& unit, const std::atomic<bool>* stop, bool quiet);

}  // namespace dem::cases
