#pragma once
// `dem calibrate CAL.toml`: fits uncertain parameters of a case (any case key) to target results
// (observables of its impacts by series, height and impact number). The objective is the
// weighted root-mean-square relative error over the targets; the search is a space-filling
// (Latin hypercube) start followed by a derivative-free local optimiser of NLopt (BOBYQA,
// Sbplx, Nelder-Mead or COBYLA) within bounds, once per combination of the discrete readings;
// then a one-at-a-time sensitivity table around the best point. Every evaluation is a case run
// stored under the key of its settings: reused when asked for again, resumable after a kill,
// and the same when run twice (the engine is deterministic, the start points seeded).
// The file's keys: docs/CASES.md ("Calibration").
#include <atomic>
#include <cstdint>
#include <string>
#include <vector>

#include "work_units.hpp"

namespace dem::cases {

struct CalibrationParameter {
  std::string key;            // a case key, as --set takes it ("contact.local_damping")
  double lo = 0.0, hi = 1.0;  // bounds of a continuous parameter
  bool log_scale = false;     // searched in log(value)
  double start = 0.0;         // where the search starts (has_start)
  bool has_start = false;
  std::vector<std::string> values;  // discrete readings (TOML values); empty: continuous
  bool continuous() const { return values.empty(); }
};

struct CalibrationTarget {
  std::string series;  // a series of the case
  double height = 0.0;
  int impact = 1;
  std::string observable;  // an impact observable (impact_observables())
  int relative_to = 0;     // > 0: observable(impact) / observable(relative_to), same series
  double value = 0.0, weight = 1.0;
  std::string label() const;  // "centre H10 #4/#1 peak_force_kN"
};

struct CalibrationSpec {
  std::string file, name, description;
  std::string case_file;         // the base case (absolute or relative to the working directory)
  std::vector<std::string> set;  // fixed overrides of the base case
  // Replicas: one more override per run ("bed.seed=2024": another packing of the same bed).
  // Each evaluation runs the case once per replica and scores each target on the mean of the
  // replicas' values (a ratio target: the mean of their ratios). Empty: one run.
  std::vector<std::string> replicas;
  std::vector<CalibrationParameter> parameters;
  std::vector<CalibrationTarget> targets;
  std::string algorithm = "bobyqa";  // bobyqa, sbplx, neldermead, cobyla
  int budget = 30;                   // evaluations of the search (start points included)
  int start_points = 6;              // space-filling points before the local search
  std::uint32_t seed = 1;
  double initial_step = 0.15;      // the local search's first step, of each normalised range
  double sensitivity_step = 0.1;   // of each normalised range, each side; 0: no table
  double failure_error = 10.0;     // the relative error of a target that a run did not reach
  std::vector<std::string> cases;  // checked copies of the base case per combination (internal)
};

// Reads and checks a calibration file (the base case and every parameter's bounds are loaded
// once, so a wrong key or value is refused before any run). Overrides: --set key=value of the
// calibration file itself.
CalibrationSpec load_calibration(const std::string& path,
                                 const std::vector<std::string>& overrides = {});

struct CalibrationOptions {
  std::string out_dir;    // default results/<calibration name>
  std::string cache_dir;  // prepared beds
  int threads = 0;        // 0: the case's
  bool quiet = false, figures = true;
  const std::atomic<bool>* stop = nullptr;
  WorkPool* pool = nullptr;  // other processes (MPI): batches of points, and each point's series
};

struct Evaluation {
  int index = 0;
  std::string phase;                    // "start", "search", "sensitivity", "reading"
  std::vector<std::string> assignment;  // key=value, one per parameter
  std::vector<double> u;                // the continuous parameters, normalised to [0, 1]
  double objective = 0.0;
  bool failed = false;            // a run went unstable (its guard stopped it) or was refused
  std::string message;            // why
  std::vector<double> simulated;  // per target; NaN where the run did not get there
  double wall_s = 0.0;
  bool reused = false;  // found stored from an earlier run
};

struct CalibrationResult {
  std::vector<Evaluation> evaluations;
  std::size_t best = 0;  // index into evaluations
  std::string out_dir, report, best_case;
  double wall_s = 0.0;
};

// Weighted RMS of the targets' relative errors (absolute where a target is 0); a target that
// has no simulated value counts as failure_error.
double calibration_objective(const std::vector<CalibrationTarget>& targets,
                             const std::vector<double>& simulated, double failure_error);

CalibrationResult run_calibration(const CalibrationSpec& spec, const CalibrationOptions& o);

}  // namespace dem::cases
