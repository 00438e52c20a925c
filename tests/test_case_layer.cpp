// The case layer end to end on a tiny bed: prepare, three impacts at one point, the outputs
// (summary.json, CSV columns, PNG, VTP read by VTK), determinism (twice, 1 and 2 threads), and
// resuming a run killed with SIGKILL or stopped with SIGINT.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cctype>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <thread>
#include <vector>

#include "app/huge_pages.hpp"
#include "cases/lib/impact.hpp"
#include "cases/lib/plate.hpp"
#include "dem_cli.hpp"
#include "engine/checkpoint.hpp"
#include "engine/files.hpp"

namespace fs = std::filesystem;

namespace dem {
namespace {

const std::string kDem = DEM_BINARY;
const std::string kCases = DEM_TEST_CASES;

fs::path scratch(const std::string& name) {
  return test::scratch_dir("dem_case_layer", name);
}
fs::path cache() {
  return test::bed_cache();
}
int run(const std::string& args, std::string* output = nullptr) {
  return test::run_dem(args, output);
}

// The tiny bed prepared into the shared cache (once per build), its checkpoint's path; empty
// (and the command's output in *log) if the preparation failed.
std::string tiny_bed_checkpoint(std::string* log) {
  if (run("prepare " + kCases + "/tiny_bed.toml --cache " + cache().string(), log) != 0) return "";
  for (const auto& e : fs::directory_iterator(cache()))
    if (e.path().filename().string().rfind("tiny-", 0) == 0 && e.path().extension() == ".ckpt")
      return e.path().string();
  return "";
}

std::string tiny_run(const fs::path& out, const std::string& extra = "") {
  return "run " + kCases + "/tiny_impacts.toml --quiet --cache " + cache().string() + " --out " +
         out.string() + " " + extra;
}

// Impact results without the wall-clock fields, and the CSV histories, by file name.
std::map<std::string, std::string> results_of(const fs::path& out) {
  std::map<std::string, std::string> r;
  for (const auto& e : fs::recursive_directory_iterator(out)) {
    const std::string name = e.path().filename().string();
    if (e.path().parent_path().filename() == "impacts" ||
        e.path().string().find("/impacts/") != std::string::npos)
      continue;
    if (name.rfind("impact_", 0) != 0) continue;
    std::string text = read_file(e.path().string());
    if (e.path().extension() == ".toml") {
      std::istringstream in(text);
      std::string line, kept;
      while (std::getline(in, line))
        if (line.rfind("wall_s", 0) != 0 && line.rfind("phases_s", 0) != 0) kept += line + "\n";
      text = kept;
    }
    r[fs::relative(e.path(), out).string()] = text;
  }
  return r;
}

double number_in(const std::string& toml_text, const std::string& key) {
  std::istringstream in(toml_text);
  std::string line;
  while (std::getline(in, line))
    if (line.rfind(key + " = ", 0) == 0) return std::stod(line.substr(key.size() + 3));
  return NAN;
}

bool python_has(const std::string& module) {
  return std::system(("/usr/bin/python3 -c 'import " + module + "' > /dev/null 2>&1").c_str()) == 0;
}

TEST(CaseLayer, TinyBedThreeImpacts) {
  const fs::path out = scratch("three");
  std::string log;
  ASSERT_EQ(run(tiny_run(out), &log), 0) << log;
  // summary.json parses and has the documented keys
  const std::string check =
      "/usr/bin/python3 -c \"import json,sys; s=json.load(open('" +
      (out / "summary.json").string() +
      "')); assert all(k in s for k in "
      "('case','version','bed','contact','dt_s','threads','series','timing')); "
      "i=s['series'][0]['impacts']; assert len(i)==3; "
      "assert all(k in i[0] for k in "
      "('index','x_m','y_m','peak_force_kN','peak_time_s','contact_duration_s','max_penetration_m',"
      "'residual_penetration_m')); "
      "assert all(k in s['bed'] for k in ('particles','porosity','depth_m','coordination'))\"";
  EXPECT_EQ(std::system(check.c_str()), 0) << "summary.json does not parse or lacks keys";
  // each impact's timing: its steps, and the engine's phases within its wall time
  const std::string timing =
      "/usr/bin/python3 -c \"import json; s=json.load(open('" + (out / "summary.json").string() +
      "')); i=s['series'][0]['impacts']; t=[x['timing'] for x in i]; "
      "assert all(x['steps'] > 0 and x['ms_per_step'] > 0 and x['rebuilds'] >= 1 for x in t); "
      "p=[x['phases_s'] for x in t]; "
      "assert all(q['sand_sand'] > 0 and q['gather'] > 0 and q['rebuild'] <= q['neighbours'] "
      "and q['partial_rebuild'] <= q['rebuild'] for q in p); "
      "assert all(0 <= v <= x['wall_s'] for q,x in zip(p,t) for v in q.values()), (p,t); "
      "assert sum(x['steps'] for x in t) <= s['timing']['steps']\"";
  EXPECT_EQ(std::system(timing.c_str()), 0) << "an impact's timing is missing or inconsistent";
  const fs::path dir = out / "centre-H2";
  {  // the stored result keeps the timing (a reused impact reports it again)
    const std::string stored = read_file((dir / "impact_1.toml").string());
    const cases::ImpactResult r = cases::impact_result_from_toml(stored, "impact_1.toml");
    EXPECT_GT(r.phases.sand_sand, 0.0);
    EXPECT_GT(r.phases.gather, 0.0);
    EXPECT_GE(r.rebuilds, 1u);
    // a result stored by an older version (no timing keys) reads with zeros
    std::istringstream in(stored);
    std::string line, older;
    while (std::getline(in, line))
      if (line.rfind("phases_s", 0) != 0 && line.rfind("rebuilds", 0) != 0 &&
          line.rfind("partial_rebuilds", 0) != 0 && line.rfind("prunes", 0) != 0)
        older += line + "\n";
    const cases::ImpactResult o = cases::impact_result_from_toml(older, "older.toml");
    EXPECT_EQ(o.phases.sand_sand, 0.0);
    EXPECT_EQ(o.rebuilds, 0u);
    EXPECT_EQ(o.peak_force_kN, r.peak_force_kN);
  }
  const double first =
      number_in(read_file((dir / "impact_1.toml").string()), "residual_penetration_m");
  const double third =
      number_in(read_file((dir / "impact_3.toml").string()), "residual_penetration_m");
  std::printf("residual penetration: after impact 1 %.4f m, after impact 3 %.4f m\n", first, third);
  EXPECT_GT(third, first);
  for (int k = 1; k <= 3; ++k) {
    std::ifstream csv(dir / ("impact_" + std::to_string(k) + ".csv"));
    std::string header, row;
    std::getline(csv, header);
    EXPECT_EQ(header, cases::kImpactCsvHeader);
    int rows = 0;
    while (std::getline(csv, row)) ++rows;
    EXPECT_GT(rows, 50);
  }
  if (python_has("matplotlib")) {
    int pngs = 0;
    for (const auto& e : fs::directory_iterator(out / "figures")) {
      const std::string b = read_file(e.path().string());
      ASSERT_GT(b.size(), 1000u) << e.path();
      EXPECT_EQ(b.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8)) << e.path();
      ++pngs;
    }
    EXPECT_GE(pngs, 4);
  } else {
    EXPECT_NE(log.find("figures: not made"), std::string::npos) << log;
  }
}

// A cache directory that cannot take the bed is refused before the preparation is spent (a
// bed of the study takes minutes to prepare), naming the directory.
TEST(CaseLayer, ACacheThatCannotTakeTheBedIsRefusedBeforeThePreparation) {
  const fs::path out = scratch("bad_cache");
  const fs::path not_a_dir = out / "cache_file";
  write_file_atomically(not_a_dir.string(), "a file where the cache directory should be\n");
  std::string log;
  EXPECT_NE(run("prepare " + kCases + "/tiny_bed.toml --cache " + not_a_dir.string(), &log), 0);
  EXPECT_NE(log.find("cache directory '" + not_a_dir.string() + "'"), std::string::npos) << log;
  EXPECT_NE(log.find("nothing was prepared"), std::string::npos) << log;
  EXPECT_EQ(log.find("preparing bed"), std::string::npos) << log;  // (refused before)
}

// A block of pebbles (a clump) as the rock: the impact runs, measures the sand's force on all
// pebbles and the penetration of the lowest pebble, and says what the rock was.
TEST(CaseLayer, ABlockRockImpactsTheTinyBed) {
  const fs::path out = scratch("block");
  std::string log;
  ASSERT_EQ(run("run " + kCases + "/tiny_block.toml --quiet --no-figures --cache " +
                    cache().string() + " --out " + out.string(),
                &log),
            0)
      << log;
  const std::string toml = read_file((out / "centre-H2" / "impact_1.toml").string());
  const double peak = number_in(toml, "peak_force_kN"), pen = number_in(toml, "max_penetration_m");
  // the block's weight: 2187 x 0.1 x 0.1 x 0.08 kg; it falls at sqrt(2 g 2) = 6.3 m/s
  const double weight_kN = 2187 * 0.1 * 0.1 * 0.08 * 9.8 / 1e3;
  std::printf("block impact: peak %.3f kN (%.0f x its weight), max penetration %.4f m\n", peak,
              peak / weight_kN, pen);
  EXPECT_GT(peak, 10 * weight_kN);
  EXPECT_GT(pen, 0.002);
  EXPECT_LT(pen, 0.08) << "not through the 0.3 m bed";
  const std::string summary = read_file((out / "summary.json").string());
  EXPECT_NE(summary.find("\"shape\" : \"block\""), std::string::npos);
  EXPECT_NE(summary.find("\"pebbles\" : 18"), std::string::npos);
}

TEST(CaseLayer, VtpOpensInVtk) {
  if (!python_has("vtk")) GTEST_SKIP() << "python3-vtk9 is not installed";
  const fs::path out = scratch("vtp");
  ASSERT_EQ(run(tiny_run(out, "--no-figures --set heights=[1.5]")), 0);
  const fs::path vtp = out / "centre-H1.5" / "impact_1.vtp";
  // the cut CSV holds the same selection: one row per point
  std::ifstream cut(out / "centre-H1.5" / "impact_1_cut.csv");
  std::string line;
  int points = -1;
  while (std::getline(cut, line)) ++points;
  const std::string probe = out.string() + "/probe.txt";
  const std::string cmd =
      "/usr/bin/python3 -c \"import vtk; r=vtk.vtkXMLPolyDataReader(); r.SetFileName('" +
      vtp.string() +
      "'); r.Update(); o=r.GetOutput(); d=o.GetPointData(); "
      "print(o.GetNumberOfPoints(), d.GetNumberOfArrays(), ' '.join(d.GetArrayName(k) for k in "
      "range(d.GetNumberOfArrays())))\" > " +
      probe;
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  std::istringstream in(read_file(probe));
  int n = 0, arrays = 0;
  in >> n >> arrays;
  std::string names;
  std::getline(in, names);
  EXPECT_EQ(n, points);
  EXPECT_GT(n, 100);
  EXPECT_EQ(arrays, 5) << names;
  EXPECT_NE(names.find("displacement_z"), std::string::npos) << names;
  EXPECT_NE(names.find("velocity"), std::string::npos) << names;
}

TEST(CaseLayer, SameSummaryTwiceAndForOneAndTwoThreads) {
  const fs::path a = scratch("twice_a"), b = scratch("twice_b"), c = scratch("one_thread");
  ASSERT_EQ(run(tiny_run(a, "--no-figures")), 0);
  ASSERT_EQ(run(tiny_run(b, "--no-figures")), 0);
  ASSERT_EQ(run(tiny_run(c, "--no-figures --threads 1")), 0);
  const auto ra = results_of(a);
  EXPECT_GE(ra.size(), 6u);
  EXPECT_EQ(ra, results_of(b));
  EXPECT_EQ(ra, results_of(c));
}

// The timing counters and the engine's fingerprint of a run's summary.json.
std::string run_counts(const fs::path& out) {
  const std::string probe = (out / "counts.txt").string();
  const std::string cmd = "/usr/bin/python3 -c \"import json; s=json.load(open('" +
                          (out / "summary.json").string() +
                          "')); t=s['timing']; print(t['impacts_run'], t['impacts_reused'], "
                          "s['engine'])\" > " +
                          probe;
  if (std::system(cmd.c_str()) != 0) return "summary.json unreadable";
  return read_file(probe);
}

TEST(CaseLayer, ImpactsAreReusedOnlyForTheSameBedGrainByGrain) {
  // A second run reuses the stored impacts; a bed of the same specification but not the same
  // grains (prepared again by another engine, here moved by a nanometre) runs them again.
  const fs::path out = scratch("reuse"), other_cache = scratch("reuse_cache");
  ASSERT_EQ(run(tiny_run(out, "--no-figures")), 0);
  const std::string first = run_counts(out);
  ASSERT_EQ(first.substr(0, 4), "3 0 ") << first;
  EXPECT_EQ(first.size(), std::string("3 0 ").size() + 16 + 1) << "a 16-digit fingerprint";
  ASSERT_EQ(run(tiny_run(out, "--no-figures")), 0);
  EXPECT_EQ(run_counts(out), "0 3 " + first.substr(4)) << "the same bed and engine: reused";
  for (const auto& e : fs::directory_iterator(cache())) {  // the same bed, one grain moved
    if (e.path().extension() != ".ckpt") continue;
    Checkpoint cp = read_checkpoint(e.path().string());
    cp.state.store.x[0] += 1e-9;
    write_checkpoint((other_cache / e.path().filename()).string(), cp.state, cp.metadata);
  }
  const std::string moved = "run " + kCases + "/tiny_impacts.toml --quiet --no-figures --cache " +
                            other_cache.string() + " --out " + out.string();
  ASSERT_EQ(run(moved), 0);
  EXPECT_EQ(run_counts(out), first) << "another bed: run again";
}

TEST(CaseLayer, StudyWritesTheReportWithTheAlphaFit) {
  const fs::path out = scratch("study");
  std::string log;
  ASSERT_EQ(run("study " + kCases + "/tiny_study --quiet --cache " + cache().string() + " --out " +
                    out.string(),
                &log),
            0)
      << log;
  const std::string report = read_file((out / "report.md").string());
  for (const char* part : {"## Labiouse formula", "Least-squares fit", "a = ",
                           "| H (m) | impact t |", "Largest error of the formula", "ended by"})
    EXPECT_NE(report.find(part), std::string::npos) << part << "\n" << report;
  if (python_has("matplotlib")) {
    for (const char* png : {"figures/labiouse.png", "figures/alpha_fit.png"}) {
      const std::string b = read_file((out / png).string());
      EXPECT_EQ(b.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8)) << png;
    }
  }
}

// Whether `dem` started in this environment runs with glibc's heap in huge pages (it restarts
// itself with the tunable unless DEM_HUGE_PAGES=0 or GLIBC_TUNABLES chose already).
bool expect_huge_pages() {
  const char* tunables = std::getenv("GLIBC_TUNABLES");
  return app::tunables_with_huge_pages(tunables, std::getenv("DEM_HUGE_PAGES")).has_value() ||
         app::huge_pages_asked(tunables);
}

TEST(HugePages, TheTunableIsAddedOnceAndOnlyWhereNothingChoseAlready) {
  using app::tunables_with_huge_pages;
  EXPECT_EQ(tunables_with_huge_pages(nullptr, nullptr), "glibc.malloc.hugetlb=1");
  EXPECT_EQ(tunables_with_huge_pages("", nullptr), "glibc.malloc.hugetlb=1");
  EXPECT_EQ(tunables_with_huge_pages("glibc.malloc.check=3", "1"),
            "glibc.malloc.check=3:glibc.malloc.hugetlb=1");
  // the restarted process finds it set and goes on (no second restart)
  EXPECT_EQ(tunables_with_huge_pages("glibc.malloc.hugetlb=1", nullptr), std::nullopt);
  EXPECT_EQ(tunables_with_huge_pages("glibc.malloc.check=3:glibc.malloc.hugetlb=1", nullptr),
            std::nullopt);
  EXPECT_EQ(tunables_with_huge_pages("glibc.malloc.hugetlb=0", nullptr), std::nullopt);  // chosen
  EXPECT_EQ(tunables_with_huge_pages(nullptr, "0"), std::nullopt);  // DEM_HUGE_PAGES=0: off
  EXPECT_TRUE(app::huge_pages_asked("glibc.malloc.check=3:glibc.malloc.hugetlb=1"));
  EXPECT_FALSE(app::huge_pages_asked("glibc.malloc.hugetlb=0"));
  EXPECT_FALSE(app::huge_pages_asked(nullptr));
}

TEST(HugePages, TheGrantedShareIsReadFromSmapsRollup) {
  const std::string rollup =
      "55d0c0000000-7ffd4a1f2000 ---p 00000000 00:00 0    [rollup]\n"
      "Rss:             1642328 kB\n"
      "ShmemPmdMapped:        0 kB\n"
      "AnonHugePages:   1583104 kB\n";
  EXPECT_EQ(app::smaps_field_kb(rollup, "AnonHugePages"), 1583104);
  EXPECT_EQ(app::smaps_field_kb(rollup, "Rss"), 1642328);
  EXPECT_EQ(app::smaps_field_kb(rollup, "PmdMapped"), std::nullopt);  // only a whole field name
  EXPECT_EQ(app::smaps_field_kb(rollup, "Swap"), std::nullopt);
  EXPECT_EQ(app::smaps_field_kb("AnonHugePages: n/a\n", "AnonHugePages"), std::nullopt);
  EXPECT_EQ(app::smaps_field_kb(rollup, ""), std::nullopt);
}

// `dem bench` on a prepared bed (a checkpoint) with a rock pushed in: the JSON carries the keys
// the issue names, and the rock made the lists rebuild.
TEST(CaseLayer, BenchRunsOnAPreparedBedWithTheRock) {
  std::string log;
  const std::string ckpt = tiny_bed_checkpoint(&log);
  ASSERT_FALSE(ckpt.empty()) << log;
  const fs::path out = scratch("bench");
  ASSERT_EQ(run("bench --bed " + ckpt +
                    " --steps 300 --warmup 0 --threads 2 --rock --rock-radius 0.05 --rock-speed 5 "
                    "--json",
                &log),
            0)
      << log;
  const std::string json = (out / "bench.json").string();
  write_file_atomically(json, log);
  const std::string check =
      "/usr/bin/python3 -c \"import json; d=json.load(open('" + json +
      "')); assert all(k in d for k in ('ms_per_step','particle_steps_per_s',"
      "'contacts_per_particle','rebuilds','threads','kernel','particles')), d; "
      "assert d['particles']==1800 and d['threads']==2 and d['kernel']=='packed', d; "
      "assert d['rebuilds']+d['partial_rebuilds']>0 and d['rock'] and d['ms_per_step']>0, d; "
      "assert d['grains_relisted']>=d['partial_rebuilds'], d; "
      "assert d['steal_share'] is None or 0<=d['steal_share']<=1, d; "
      "assert d['huge_pages']==" +
      std::string(expect_huge_pages() ? "True" : "False") +
      ", d; "
      "assert d['huge_pages_resident_mb'] is not None and "
      "0<=d['huge_pages_resident_mb']<=d['peak_rss_mb'], d; "
      "assert d['phases_s']['partial_rebuild']<=d['phases_s']['rebuild'], d; "
      "assert all(k in d['phases_s'] for k in "
      "('rebuild','sand_sand','walls','bodies','integrate')) "
      "and d['phases_s']['rebuild']>0, d\"";
  EXPECT_EQ(std::system(check.c_str()), 0) << log;
  // The final state's digest: the same on one thread (results never depend on the thread
  // count), another after one step fewer (it reads the state, it is not a constant).
  const auto digest = [&](const std::string& args) {
    std::string text;
    EXPECT_EQ(run("bench --bed " + ckpt + " --warmup 0 --rock --rock-radius 0.05 --rock-speed 5 " +
                      args + " --json",
                  &text),
              0)
        << text;
    const std::size_t at = text.find("\"state_digest\": \"");
    return at == std::string::npos ? std::string("none") : text.substr(at + 17, 16);
  };
  const std::string two = digest("--steps 300 --threads 2");
  EXPECT_EQ(two.find_first_not_of("0123456789abcdef"), std::string::npos) << two;
  EXPECT_EQ(digest("--steps 300 --threads 1"), two);
  EXPECT_NE(digest("--steps 299 --threads 2"), two);
  {  // glibc's heap left in small pages (no restart): the same state
    const char* before = std::getenv("DEM_HUGE_PAGES");
    const std::string saved = before == nullptr ? "" : before;
    setenv("DEM_HUGE_PAGES", "0", 1);
    EXPECT_EQ(digest("--steps 300 --threads 2"), two);
    if (before == nullptr)
      unsetenv("DEM_HUGE_PAGES");
    else
      setenv("DEM_HUGE_PAGES", saved.c_str(), 1);
  }
  // Each contact model of `--model`: said in the JSON, its own time step and results, and
  // independent of the thread count too.
  std::map<std::string, std::string> by_model;
  for (const std::string model : {"peers", "paper", "lammps-validation"}) {
    std::string text;
    ASSERT_EQ(run("bench --bed " + ckpt +
                      " --steps 100 --warmup 0 --threads 2 --rock "
                      "--rock-radius 0.05 --rock-speed 5 --json --model " +
                      model,
                  &text),
              0)
        << text;
    EXPECT_NE(text.find("\"model\": \"" + model + "\""), std::string::npos) << text;
    by_model[model] = digest("--steps 100 --threads 2 --model " + model);
    EXPECT_EQ(digest("--steps 100 --threads 1 --model " + model), by_model[model]) << model;
  }
  EXPECT_NE(by_model["peers"], by_model["paper"]);
  EXPECT_NE(by_model["paper"], by_model["lammps-validation"]);
  EXPECT_NE(run("bench --bed " + ckpt + " --steps 1 --model pfc", &log), 0);
  EXPECT_NE(run("bench --bed " + (out / "missing.ckpt").string() + " --steps 1", &log), 0);
  EXPECT_NE(log.find("missing.ckpt"), std::string::npos) << log;
}

pid_t spawn(const std::string& args) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    const std::string cmd = "exec " + kDem + " " + args + " > /dev/null 2>&1";
    ::execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  return pid;
}

bool wait_for_files(const fs::path& dir, const std::string& name, int count, double seconds) {
  const auto t0 = std::chrono::steady_clock::now();
  while (std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() < seconds) {
    int n = 0;
    if (fs::exists(dir))
      for (const auto& e : fs::recursive_directory_iterator(dir)) n += e.path().filename() == name;
    if (n >= count) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return false;
}

void expect_no_temporaries(const fs::path& out) {
  for (const auto& e : fs::recursive_directory_iterator(out))
    EXPECT_EQ(e.path().filename().string().find(".tmp."), std::string::npos) << e.path();
}

// A bed handed over as a data file whose box does not start at z = 0: the penetration is measured
// from the bed's own surface. The same bed lifted by 3 m gives the same impact (to round-off: the
// coordinates differ in their last bits). Before: the surface, stored above the box floor, was
// used as an absolute height, and the lifted bed reported a penetration 3 m too small.
TEST(CaseLayer, APenetrationIsMeasuredFromTheSurfaceOfAShiftedBed) {
  std::string log;
  const std::string ckpt = tiny_bed_checkpoint(&log);
  ASSERT_FALSE(ckpt.empty()) << log;
  const fs::path dir = scratch("shifted");
  const std::string flat = (dir / "flat.data").string(), lifted = (dir / "lifted.data").string();
  ASSERT_EQ(run("bench --bed " + ckpt + " --write-data " + flat, &log), 0) << log;
  {  // the same file, every z (box and grains) 3 m higher
    std::istringstream in(read_file(flat));
    std::ostringstream out;
    out.precision(17);
    std::string line;
    bool atoms = false;
    while (std::getline(in, line)) {
      std::istringstream words(line);
      std::vector<std::string> w;
      for (std::string x; words >> x;) w.push_back(x);
      if (w.size() == 4 && w[2] == "zlo") {
        out << std::stod(w[0]) + 3.0 << " " << std::stod(w[1]) + 3.0 << " zlo zhi\n";
        continue;
      }
      if (!w.empty() && w[0] == "Atoms") atoms = true;
      if (atoms && w.size() >= 7 && std::isdigit(static_cast<unsigned char>(w[0][0]))) {
        w[6] = [&] {
          std::ostringstream z;
          z.precision(17);
          z << std::stod(w[6]) + 3.0;
          return z.str();
        }();
        for (std::size_t k = 0; k < w.size(); ++k) out << (k ? " " : "") << w[k];
        out << "\n";
        continue;
      }
      out << line << "\n";
    }
    write_file_atomically(lifted, out.str());
  }
  auto first_impact = [&](const std::string& bed, const std::string& name) {
    const fs::path out = scratch(name);
    std::string said;
    EXPECT_EQ(run("run " + kCases + "/tiny_single.toml --quiet --no-figures --bed " + bed +
                      " --out " + out.string(),
                  &said),
              0)
        << said;
    return cases::impact_result_from_toml(read_file((out / "centre-H2" / "impact_1.toml").string()),
                                          name);
  };
  const cases::ImpactResult a = first_impact(flat, "flat"), b = first_impact(lifted, "lifted");
  ASSERT_GT(a.max_penetration_m, 0.005);
  EXPECT_NEAR(b.max_penetration_m, a.max_penetration_m, 0.02 * a.max_penetration_m);
  EXPECT_NEAR(b.peak_force_kN, a.peak_force_kN, 0.02 * a.peak_force_kN);
}

// The virtual plate bearing test on the tiny bed: the plate goes down to first contact, the
// settlements count from there (the seating step's is not zero by construction), grow with the
// load, the steps of the M_E interval are held, and M_E = D dp/ds is positive. (The study runs
// it on the large bed.) Before: the settlements counted from the seated plate (0.00 mm at the
// first step by construction), and with the servo steering by the instantaneous force no step
// of this test was held (the few grains under a plate make it jump by tens of per cent).
TEST(CaseLayer, PlateBearingTestOnATinyBed) {
  std::string log;
  const std::string ckpt = tiny_bed_checkpoint(&log);
  ASSERT_FALSE(ckpt.empty()) << log;
  const Checkpoint bed = read_checkpoint(ckpt);
  const cases::ImpactCase c = cases::load_impact_case(kCases + "/tiny_single.toml", {}).front();
  cases::PlateTestSpec spec;
  spec.diameter = 0.15;  // 5 grain diameters
  spec.loads_kN_m2 = {2, 5, 10, 15, 20};
  spec.me_from = 10, spec.me_to = 20;
  const Box& dom = bed.state.config.domain;
  std::vector<std::string> said;
  const cases::PlateTestResult r = cases::plate_bearing_test(
      bed.state, c.contact, 0.5 * (dom.lower.x + dom.upper.x), 0.5 * (dom.lower.y + dom.upper.y),
      spec, 2, [&](const std::string& line) { said.push_back(line); });
  ASSERT_EQ(r.curve.size(), 5u);
  EXPECT_GT(r.contact_s, 0.0);
  EXPECT_LT(r.contact_s, 0.03);  // 1 mm above the surface at 0.05 m/s: 0.02 s
  EXPECT_GT(r.curve[0][1], 0.0) << "the seating load settles the plate from its first contact";
  for (std::size_t k = 1; k < r.curve.size(); ++k)
    EXPECT_GT(r.curve[k][1], r.curve[k - 1][1]) << "step " << k;
  for (std::size_t k = 2; k < r.held.size(); ++k) EXPECT_TRUE(r.held[k]) << "step " << k;
  EXPECT_EQ(r.me_from, 10.0);  // the interval asked for, held
  EXPECT_GT(r.me_kN_m2, 0.0);
  std::ostringstream all;
  for (const auto& l : said) all << l << "\n";
  std::printf("plate test on the tiny bed: M_E %.0f kN/m^2, contact after %.4f s\n%s", r.me_kN_m2,
              r.contact_s, all.str().c_str());
  // a plate that does not fit on the bed is refused
  spec.diameter = 2.0;
  EXPECT_THROW(cases::plate_bearing_test(bed.state, c.contact, 0.25, 0.25, spec, 2, nullptr),
               Error);
}

TEST(CaseLayer, ResumesAfterSigkillWithTheSameResults) {
  const fs::path ref = scratch("uninterrupted"), out = scratch("killed");
  ASSERT_EQ(run(tiny_run(ref, "--no-figures")), 0);
  // Make sure the bed is prepared (cached) so the kill lands inside the impacts.
  const pid_t pid = spawn(tiny_run(out, "--no-figures"));
  ASSERT_TRUE(wait_for_files(out / "impacts", "state.ckpt", 1, 120)) << "no impact finished";
  ASSERT_EQ(::kill(pid, SIGKILL), 0);
  int status = 0;
  ::waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFSIGNALED(status)) << "the run ended before the kill";
  int finished = 0;
  for (const auto& e : fs::recursive_directory_iterator(out / "impacts"))
    finished += e.path().filename() == "state.ckpt";
  std::printf("killed with %d of 3 impacts finished\n", finished);
  EXPECT_LT(finished, 3);
  std::string log;
  ASSERT_EQ(run(tiny_run(out, "--no-figures"), &log), 0) << log;
  EXPECT_EQ(results_of(out), results_of(ref));
  expect_no_temporaries(out);  // a kill mid-write leaves NAME.tmp.PID; the resumed run removes it
}

TEST(CaseLayer, SigintStopsCleanlyAndTheRunContinues) {
  const fs::path ref = scratch("uninterrupted2"), out = scratch("interrupted");
  ASSERT_EQ(run(tiny_run(ref, "--no-figures")), 0);
  const pid_t pid = spawn(tiny_run(out, "--no-figures"));
  ASSERT_TRUE(wait_for_files(out / "impacts", "state.ckpt", 1, 120));
  ASSERT_EQ(::kill(pid, SIGINT), 0);
  int status = 0;
  ::waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status));
  int finished = 0;
  for (const auto& e : fs::recursive_directory_iterator(out / "impacts"))
    finished += e.path().filename() == "state.ckpt";
  // The signal lands 20 ms at most after the first of three impacts (each takes longer): the
  // run was stopped, and says so with 130 (docs/CASES.md).
  ASSERT_LT(finished, 3) << "the run ended before the signal";
  EXPECT_EQ(WEXITSTATUS(status), 130);
  expect_no_temporaries(out);
  ASSERT_EQ(run(tiny_run(out, "--no-figures")), 0);
  EXPECT_EQ(results_of(out), results_of(ref));
}

}  // namespace
}  // namespace dem
