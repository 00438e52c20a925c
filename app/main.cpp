// The `dem` command line. Subcommands:
//   dem                 the default case: cases/paper/centre.toml at H = 10 m
//   dem demo            a rock dropped on a small bed (seconds)
//   dem prepare BED     prepare a bed and save it as a checkpoint
//   dem run CASE        run the impact series of a case file
//   dem study DIR       run a whole study (cases/paper) and write its report
//   dem calibrate CAL   fit a case's parameters to target results
//   dem bench ...       time steps of the large bed (the peers' model), per-phase breakdown
// Under mpirun (or srun), run, study and calibrate spread their series over the ranks
// (mpi_runtime.hpp); the other commands run on rank 0 alone.
#include <malloc.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <cstdlib>
#include <exception>

#include "commands.hpp"
#include "engine/errors.hpp"
#include "huge_pages.hpp"
#include "mpi_runtime.hpp"

namespace {

// glibc's heap in transparent huge pages (huge_pages.hpp): the process starts itself once more
// with the tunable that asks for them, which glibc reads only at start. Returns only where
// nothing is to change or the restart failed (the run then goes on as it started).
void restart_with_huge_pages(char** argv) {
  const auto tunables = dem::app::tunables_with_huge_pages(std::getenv("GLIBC_TUNABLES"),
                                                           std::getenv("DEM_HUGE_PAGES"));
  if (!tunables || setenv("GLIBC_TUNABLES", tunables->c_str(), 1) != 0) return;
  execv("/proc/self/exe", argv);
}

int run(int argc, char** argv, dem::cases::WorkPool* pool) {
  CLI::App app{
      "dem: a SIMD- and cache-optimised discrete element engine (rockfall on sand cushions)"};
  app.require_subcommand(0, 1);
  dem::app::DemoOptions demo;
  dem::app::BenchOptions bench;
  auto* demo_cmd = app.add_subcommand(
      "demo", "drop a rock on a small prepared bed (seconds; the default job is the centre case)");
  dem::app::add_demo_options(*demo_cmd, demo);
  auto* bench_cmd =
      app.add_subcommand("bench", "time steps of the 76,801-sphere bed with the peers' model");
  dem::app::add_bench_options(*bench_cmd, bench);
  dem::app::PrepareOptions prepare;
  auto* prepare_cmd = app.add_subcommand("prepare", "prepare a bed and save it as a checkpoint");
  dem::app::add_prepare_options(*prepare_cmd, prepare);
  dem::app::RunOptions run;
  auto* run_cmd = app.add_subcommand("run", "run the impact series of a case file");
  dem::app::add_run_options(*run_cmd, run);
  dem::app::StudyOptions study;
  auto* study_cmd = app.add_subcommand("study", "run a whole study and write its report");
  dem::app::add_study_options(*study_cmd, study);
  dem::app::CalibrateOptions calibrate;
  auto* calibrate_cmd = app.add_subcommand(
      "calibrate", "fit a case's uncertain parameters to target results (NLopt)");
  dem::app::add_calibrate_options(*calibrate_cmd, calibrate);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help prints and exits 0; every usage error (an unknown subcommand or option, a missing
    // or malformed argument) exits 2, as the other input errors do (CLI11's own codes vary)
    return app.exit(e) == 0 ? 0 : 2;
  }
  run.pool = study.pool = calibrate.pool = pool;
  if (*bench_cmd) return dem::app::run_bench(bench);
  if (*prepare_cmd) return dem::app::run_prepare(prepare);
  if (*run_cmd) return dem::app::run_case_command(run);
  if (*study_cmd) return dem::app::run_study_command(study);
  if (*calibrate_cmd) return dem::app::run_calibrate_command(calibrate);
  if (*demo_cmd) return dem::app::run_demo(demo);
  // No subcommand: the default case, the centre series at one height.
  dem::app::RunOptions def;
  def.file = dem::app::default_case_path();
  def.set = {"heights=[10]"};
  def.out = "results/default";
  def.pool = pool;
  std::fprintf(
      stderr,
      "dem: the default case: %s at H = 10 m (prepares the 76,801-grain bed once, then four "
      "impacts; see `dem --help` for the other commands)\n",
      def.file.c_str());
  return dem::app::run_case_command(def);
}

}  // namespace

int main(int argc, char** argv) {
  restart_with_huge_pages(argv);
  // Keep freed memory in the heap: on the target VMs every fresh page costs ~14 us to fault in.
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
  try {
    dem::app::MpiRuntime mpi(argc, argv);  // MPI_Init when launched by mpirun, else nothing
    if (mpi.rank() > 0) return mpi.serve();
    try {
      return run(argc, argv, mpi.pool());
    } catch (const dem::Error& e) {  // reported before the other ranks are released
      std::fprintf(stderr, "dem: error: %s\n", e.what());
      return 2;
    }
  } catch (const dem::Error& e) {
    std::fprintf(stderr, "dem: error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "dem: unexpected failure: %s\n", e.what());
    return 3;
  } catch (...) {
    std::fprintf(stderr, "dem: unexpected failure\n");
    return 3;
  }
}
