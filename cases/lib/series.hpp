#pragma once
// Runs the impact series of a case: every variant (sweep combination) x series x drop height,
// each from the same prepared bed. Every finished impact is stored (results, then the state, each
// written atomically) under a key of everything it depends on, so an interrupted run continues
// from the last finished impact, and an impact sequence that another series already ran (the
// first, centre impact of "after O" series) is reused rather than run again.
#include <atomic>
#include <string>
#include <vector>

#include "case_file.hpp"
#include "impact.hpp"
#include "prepare.hpp"
#include "work_units.hpp"

namespace dem::cases {

struct RunOptions {
  std::string out_dir = "results";
  std::string bed_file;   // a checkpoint or LAMMPS data file instead of the case's bed
  std::string cache_dir;  // prepared beds (default: $DEM_CACHE or ./dem-cache)
  std::string store_dir;  // finished impacts (default: <out_dir>/impacts)
  int threads = 0;        // 0: the case's
  bool quiet = false;
  bool plots = true;
  const std::atomic<bool>* stop = nullptr;
  WorkPool* pool = nullptr;  // other processes that run the series first (MPI); none: all here
};

struct SeriesResult {
  std::string name, variant, dir;  // dir: relative to the output directory
  const ImpactCase* c = nullptr;
  double height_m = 0;
  std::vector<ImpactResult> impacts;
  std::string failed;  // why the series stopped early (an unstable impact), or empty
};

struct CaseResult {
  std::string name, file, version;
  std::string engine;  // the engine's fingerprint (a hash of its sources): results are its own
  BedReport bed;
  std::string bed_checkpoint;
  double dt = 0;
  int threads = 0;
  std::vector<ImpactCase> variants;
  std::vector<SeriesResult> series;
  double wall_s = 0;
  std::uint64_t steps = 0, particle_steps = 0;
  std::size_t impacts_run = 0, impacts_reused = 0, impacts_failed = 0;
};

std::string default_cache_dir();
CaseResult run_case(const std::vector<ImpactCase>& variants, const RunOptions& o);
// The case run as a pool hands it to another process (work_units.hpp).
CaseRequest case_request(const std::vector<ImpactCase>& variants, const RunOptions& o);
std::string summary_json(const CaseResult& r);  // the documented schema (docs/CASES.md)
// Writes plot_results.py into the output directory and runs it with python3 (matplotlib);
// returns a line saying what was made or why not.
std::string make_figures(const std::string& out_dir, const std::string& mode, bool quiet);

}  // namespace dem::cases
