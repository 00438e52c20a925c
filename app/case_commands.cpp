// `dem prepare BED.toml` and `dem run CASE.toml`: thin wrappers over the case layer.
#include <toml++/toml.h>

#include <cstdio>
#include <filesystem>

#include "cases/lib/calibrate.hpp"
#include "cases/lib/case_file.hpp"
#include "cases/lib/prepare.hpp"
#include "cases/lib/series.hpp"
#include "cases/lib/study.hpp"
#include "commands.hpp"
#include "engine/errors.hpp"
#include "signals.hpp"

namespace dem::app {

namespace fs = std::filesystem;

void add_prepare_options(CLI::App& cmd, PrepareOptions& o) {
  cmd.add_option("bed", o.file, "a bed file (cases/beds/*.toml) or a case file that names one")
      ->required();
  cmd.add_option("--cache", o.cache,
                 "directory of prepared beds (default $DEM_CACHE or dem-cache)");
  cmd.add_option("--set", o.set, "override a key: --set bed.seed=7 (TOML value syntax)");
  cmd.add_option("--threads", o.threads, "worker threads")->check(CLI::PositiveNumber);
  cmd.add_flag("--force", o.force, "prepare again even if a checkpoint exists");
  cmd.add_flag("--quiet", o.quiet, "no progress lines");
}

void add_run_options(CLI::App& cmd, RunOptions& o) {
  cmd.add_option("case", o.file, "a case file (cases/*.toml)")->required();
  cmd.add_option("--out", o.out, "output directory (default results/<case name>)");
  cmd.add_option("--bed", o.bed, "start from this bed: a checkpoint (.ckpt) or LAMMPS data file");
  cmd.add_option("--set", o.set, "override a key: --set heights=[50] (TOML value syntax)");
  cmd.add_option("--cache", o.cache,
                 "directory of prepared beds (default $DEM_CACHE or dem-cache)");
  cmd.add_option("--threads", o.threads, "worker threads (default: the case's)")
      ->check(CLI::PositiveNumber);
  cmd.add_flag("--no-figures", o.no_figures, "skip the PNG figures");
  cmd.add_flag("--quiet", o.quiet, "no progress lines");
}

namespace {
cases::BedCase bed_of(const std::string& file, const std::vector<std::string>& set) {
  const auto doc = toml::parse_file(file);  // syntax errors are reported by the loaders below
  if (doc.contains("bed") && doc["bed"].is_string()) {
    return cases::load_impact_case(file, set).front().bed;
  }
  return cases::load_bed_case(file, set);
}
}  // namespace

int run_prepare(const PrepareOptions& o) {
  cases::BedCase bed;
  try {
    bed = bed_of(o.file, o.set);
  } catch (const toml::parse_error&) {
    bed = cases::load_bed_case(o.file, o.set);  // reports the syntax error with its place
  }
  const std::string cache = o.cache.empty() ? cases::default_cache_dir() : o.cache;
  const std::string path = cases::bed_checkpoint_path(cache, bed);
  auto say = [&](const std::string& l) {
    if (!o.quiet) std::fprintf(stderr, "%s\n", l.c_str());
  };
  cases::PreparedBed p = (o.force || !fs::exists(path))
                             ? cases::prepare_bed(bed, o.threads, path, say)
                             : cases::load_or_prepare_bed(bed, o.threads, cache, say);
  const auto& r = p.report;
  std::printf("bed '%s': %s %s\n", bed.name.c_str(), p.reused ? "reused" : "prepared",
              p.checkpoint.c_str());
  std::printf(
      "  grains %zu, interior porosity %.4f (target %.3f +- %.3f), depth (mean top surface) "
      "%.4f m\n",
      r.particles, r.porosity, bed.target_porosity, bed.porosity_tolerance, r.surface_m);
  std::printf("  coordination %.3f, residual kinetic energy %.3e J (%.2e J per grain)\n",
              r.coordination, r.kinetic_energy,
              r.kinetic_energy / double(std::max<std::size_t>(1, r.particles)));
  std::printf("  preparation: %.3f s simulated, %.1f s wall%s\n", r.simulated_s, r.wall_s,
              p.reused ? " (when it was prepared)" : "");
  return 0;
}

int run_case_command(const RunOptions& o) {
  const auto variants = cases::load_impact_case(o.file, o.set);  // every check before any work
  cases::RunOptions ro;
  ro.out_dir = o.out.empty() ? "results/" + variants.front().name : o.out;
  ro.bed_file = o.bed;
  if (!o.bed.empty() && !fs::exists(o.bed)) throw Error("--bed " + o.bed + ": no such file");
  ro.cache_dir = o.cache;
  ro.threads = o.threads;
  ro.quiet = o.quiet;
  StopOnSignal stop;
  ro.stop = stop.flag();
  ro.pool = o.pool;
  if (o.pool) o.pool->watch(ro.stop, o.quiet);
  cases::CaseResult r;
  try {
    r = cases::run_case(variants, ro);
  } catch (const cases::Interrupted&) {
    std::fprintf(stderr,
                 "dem: stopped by signal %d; every finished impact is saved in %s. Run the same "
                 "command again to continue.\n",
                 stop.signal(), ro.out_dir.c_str());
    return 130;
  }
  if (!o.no_figures)
    std::fprintf(stderr, "%s\n", cases::make_figures(ro.out_dir, "run", o.quiet).c_str());
  std::printf(
      "%s: %zu series, %zu impacts run, %zu reused, %zu failed, %.1f s wall; %s/summary.json\n",
      r.name.c_str(), r.series.size(), r.impacts_run, r.impacts_reused, r.impacts_failed, r.wall_s,
      ro.out_dir.c_str());
  std::printf("  %-28s %4s %12s %10s %10s %10s %s\n", "series", "imp", "peak F (kN)", "t_peak(s)",
              "max pen(m)", "resid(m)", "ended by");
  for (const auto& s : r.series)
    for (const auto& i : s.impacts)
      std::printf("  %-28s %4d %12.1f %10.4f %10.4f %10.4f %s (%.3f m/s)\n", s.dir.c_str(), i.index,
                  i.peak_force_kN, i.peak_time_s, i.max_penetration_m, i.residual_penetration_m,
                  i.ended_by.c_str(), i.end_speed_m_s);
  for (const auto& s : r.series)
    if (!s.failed.empty())
      std::fprintf(stderr, "dem: %s stopped at %s\n", s.dir.c_str(), s.failed.c_str());
  return r.impacts_failed > 0 ? 4 : 0;  // 4: finished, but a series stopped on an unstable impact
}

}  // namespace dem::app

namespace dem::app {

void add_study_options(CLI::App& cmd, StudyOptions& o) {
  cmd.add_option("dir", o.dir, "a study directory holding study.toml (cases/paper)")->required();
  cmd.add_option("--out", o.out, "output directory (default results/<study name>)");
  cmd.add_option("--set", o.set, "override a key in every case: --set heights=[10]");
  cmd.add_option("--cache", o.cache,
                 "directory of prepared beds (default $DEM_CACHE or dem-cache)");
  cmd.add_option("--threads", o.threads, "worker threads (default: the cases')")
      ->check(CLI::PositiveNumber);
  cmd.add_flag("--no-figures", o.no_figures, "skip the PNG figures");
  cmd.add_flag("--quiet", o.quiet, "no progress lines");
}

int run_study_command(const StudyOptions& o) {
  cases::StudyOptions so;
  so.dir = o.dir, so.out_dir = o.out, so.cache_dir = o.cache, so.threads = o.threads;
  so.quiet = o.quiet, so.figures = !o.no_figures, so.set = o.set;
  StopOnSignal stop;
  so.stop = stop.flag();
  so.pool = o.pool;
  if (o.pool) o.pool->watch(so.stop, o.quiet);
  try {
    std::size_t failed = 0;
    const std::string report = cases::run_study(so, &failed);
    std::printf("study report: %s\n", report.c_str());
    if (failed > 0) {
      std::fprintf(stderr,
                   "dem: %zu impact(s) went unstable; their series stopped (see the report)\n",
                   failed);
      return 4;
    }
  } catch (const cases::Interrupted&) {
    std::fprintf(stderr,
                 "dem: stopped by signal %d; every finished impact is saved. Run the same command "
                 "again to continue.\n",
                 stop.signal());
    return 130;
  }
  return 0;
}

void add_calibrate_options(CLI::App& cmd, CalibrateOptions& o) {
  cmd.add_option("calibration", o.file, "a calibration file (cases/calibration/*.toml)")
      ->required();
  cmd.add_option("--out", o.out, "output directory (default results/<calibration name>)");
  cmd.add_option("--set", o.set,
                 "override a key of the calibration file: --set search.budget=10 (TOML value)");
  cmd.add_option("--cache", o.cache,
                 "directory of prepared beds (default $DEM_CACHE or dem-cache)");
  cmd.add_option("--threads", o.threads, "worker threads (default: the case's)")
      ->check(CLI::PositiveNumber);
  cmd.add_flag("--no-figures", o.no_figures, "skip the PNG figures");
  cmd.add_flag("--quiet", o.quiet, "no progress lines");
}

int run_calibrate_command(const CalibrateOptions& o) {
  const cases::CalibrationSpec spec = cases::load_calibration(o.file, o.set);  // checks first
  cases::CalibrationOptions co;
  co.out_dir = o.out, co.cache_dir = o.cache, co.threads = o.threads;
  co.quiet = o.quiet, co.figures = !o.no_figures;
  StopOnSignal stop;
  co.stop = stop.flag();
  co.pool = o.pool;
  if (o.pool) o.pool->watch(co.stop, o.quiet);
  try {
    const cases::CalibrationResult r = cases::run_calibration(spec, co);
    const cases::Evaluation& b = r.evaluations[r.best];
    std::printf(
        "calibration '%s': %zu evaluations, %.0f s wall; best (evaluation %d) objective "
        "%.4f:\n",
        spec.name.c_str(), r.evaluations.size(), r.wall_s, b.index, b.objective);
    for (const auto& a : b.assignment) std::printf("  %s\n", a.c_str());
    std::printf("report: %s\nbest reading as a case file: %s\n", r.report.c_str(),
                r.best_case.c_str());
  } catch (const cases::Interrupted&) {
    std::fprintf(stderr,
                 "dem: stopped by signal %d; every finished evaluation is saved. Run the same "
                 "command again to continue.\n",
                 stop.signal());
    return 130;
  }
  return 0;
}

std::string default_case_path() {
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  for (const fs::path& base : {ec ? fs::path() : exe.parent_path().parent_path().parent_path(),
                               fs::path(DEM_SOURCE_DIR), fs::current_path()}) {
    const fs::path p = base / "cases" / "paper" / "centre.toml";
    if (!base.empty() && fs::exists(p)) return p.string();
  }
  throw Error(
      "the default case cases/paper/centre.toml was not found next to the program or in "
      "the current directory; give a case: dem run CASE.toml");
}

}  // namespace dem::app
