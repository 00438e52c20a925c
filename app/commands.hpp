#pragma once
#include <CLI/CLI.hpp>
#include <string>
#include <vector>

#include "cases/lib/work_units.hpp"

namespace dem::app {

struct DemoOptions {
  int threads = 2;
  bool quiet = false;
};
void add_demo_options(CLI::App& cmd, DemoOptions& o);
int run_demo(const DemoOptions& o);

struct BenchOptions {
  std::string bed;         // checkpoint or LAMMPS data file; empty: the benchmark bed
  std::string write_data;  // export the bed as a LAMMPS data file and exit
  int steps = 500, warmup = 50, threads = 2;
  std::string kernel = "packed", ordering = "morton";
  bool rock = false, json = false;
  double rock_speed = 31.3;
  double rock_radius = 0.5;
  int sort_every = 1;
  double partial_share = 0.1;        // SimulationConfig::partial_share
  double inner_renewal = 0.1;        // SimulationConfig::inner_renewal
  double partial_renewal = 0.3;      // SimulationConfig::partial_renewal
  double fast_grain_steps = 64.0;    // SimulationConfig::fast_grain_steps
  std::string slot_stores = "auto";  // SimulationConfig::slot_stores: auto | stream | cached
  std::string pipeline = "timed";    // SimulationConfig::pipeline: timed, always, never
  bool no_pipeline = false;          // = --pipeline never
  int tile = 1;
  double crop = 0.0;
  double inner_skin = 0.0;      // 0: the engine's default (skin/20)
  std::string model = "peers";  // cases::BenchModel
};
void add_bench_options(CLI::App& cmd, BenchOptions& o);
int run_bench(const BenchOptions& o);

struct PrepareOptions {
  std::string file, cache;
  std::vector<std::string> set;
  int threads = 2;
  bool force = false, quiet = false;
};
void add_prepare_options(CLI::App& cmd, PrepareOptions& o);
int run_prepare(const PrepareOptions& o);

struct RunOptions {
  std::string file, out, bed, cache;
  std::vector<std::string> set;
  int threads = 0;
  bool no_figures = false, quiet = false;
  cases::WorkPool* pool = nullptr;  // the other MPI ranks (mpi_runtime.hpp), or none
};
void add_run_options(CLI::App& cmd, RunOptions& o);
int run_case_command(const RunOptions& o);

struct StudyOptions {
  std::string dir, out, cache;
  std::vector<std::string> set;
  int threads = 0;
  bool no_figures = false, quiet = false;
  cases::WorkPool* pool = nullptr;  // the other MPI ranks (mpi_runtime.hpp), or none
};
void add_study_options(CLI::App& cmd, StudyOptions& o);
int run_study_command(const StudyOptions& o);
struct CalibrateOptions {
  std::string file, out, cache;
  std::vector<std::string> set;
  int threads = 0;
  bool no_figures = false, quiet = false;
  cases::WorkPool* pool = nullptr;  // the other MPI ranks (mpi_runtime.hpp), or none
};
void add_calibrate_options(CLI::App& cmd, CalibrateOptions& o);
int run_calibrate_command(const CalibrateOptions& o);

std::string default_case_path();  // cases/paper/centre.toml next to the program

}  // namespace dem::app
