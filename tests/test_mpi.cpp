// `mpirun -np N dem study|run|calibrate` (app/mpi_runtime.hpp): 1, 2 and 3 ranks write what one
// process writes, byte for byte but for the wall-clock fields (summary.json, every series' CSV
// history and impact table, the report); a rank killed mid-run takes the job down, and the job
// run again with another rank count continues from the stored impacts and ends with the same
// results; a series that goes unstable is recorded and the others finish, as in one process; a
// calibration gives the same evaluations and the same best point.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <regex>
#include <sstream>
#include <thread>

#include "dem_cli.hpp"
#include "engine/files.hpp"

namespace fs = std::filesystem;

namespace dem {
namespace {

const std::string kCases = DEM_TEST_CASES;

std::string mpirun_prefix(int ranks) {
  // Root in CI containers; 3 ranks on 2 cores. Open MPI's own allocations live until exit:
  // LeakSanitizer (the asan build) is told not to count them.
  return "env OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 "
         "ASAN_OPTIONS=detect_leaks=0 " DEM_MPIEXEC " --oversubscribe -np " +
         std::to_string(ranks) + " " DEM_BINARY " ";
}

int run_mpi(int ranks, const std::string& args, std::string* output) {
  const std::string log =
      (fs::temp_directory_path() / ("dem_mpi_" + std::to_string(::getpid()) + ".log")).string();
  const int rc = std::system((mpirun_prefix(ranks) + args + " > " + log + " 2>&1").c_str());
  if (output) *output = read_file(log);
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

// The lines that hold wall-clock figures, and (for a resumed run) what this run itself did.
bool varies(const std::string& line, bool resumed) {
  for (const char* k : {"wall_s", "particle_steps_per_s", "Study wall time", "ms_per_step",
                        "phases_s =", "\"integrate\" :", "\"neighbours\" :", "\"rebuild\" :",
                        "\"partial_rebuild\" :", "\"sand_sand\" :", "\"walls\" :", "\"bodies\" :",
                        "\"gather\" :"})  // (an impact's timing: its phases)
    if (line.find(k) != std::string::npos) return true;
  if (resumed)
    for (const char* k : {"impacts_run", "impacts_reused", "\"steps\""})
      if (line.find(k) != std::string::npos) return true;
  return false;
}

// Every result file under `dir` (the store of impacts aside: its layout is by key), with the
// varying lines left out and the wall column of the report's case table cut.
std::map<std::string, std::string> results_of(const fs::path& dir, bool resumed = false) {
  std::map<std::string, std::string> out;
  const std::regex wall_column(R"(\| [0-9.]+ \|$)"), wall_figure(R"([0-9.]+ s wall)");
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (!e.is_regular_file()) continue;
    const std::string rel = fs::relative(e.path(), dir).string();
    if (rel.rfind("impacts/", 0) == 0 || rel.rfind("evaluations/", 0) == 0) continue;
    std::istringstream in(read_file(e.path().string()));
    std::string line, kept;
    bool cases_table = false;
    while (std::getline(in, line)) {
      if (varies(line, resumed)) continue;
      if (line.rfind("## ", 0) == 0) cases_table = line == "## Cases";
      if (cases_table && line.rfind("| tiny", 0) == 0)
        line = std::regex_replace(line, wall_column, "|");
      // paths into the output directory (a failure names its last state) compare as OUT/...
      for (std::size_t at; (at = line.find(dir.string())) != std::string::npos;)
        line.replace(at, dir.string().size(), "OUT");
      kept += std::regex_replace(line, wall_figure, "(wall)") + "\n";
    }
    out[rel] = kept;
  }
  return out;
}

void expect_same_results(const fs::path& a, const fs::path& b, bool resumed = false) {
  const auto ra = results_of(a, resumed), rb = results_of(b, resumed);
  ASSERT_FALSE(ra.empty());
  for (const auto& [rel, text] : ra) {
    const auto it = rb.find(rel);
    ASSERT_NE(it, rb.end()) << rel << " missing in " << b;
    EXPECT_EQ(text, it->second) << rel;
  }
  for (const auto& [rel, text] : rb) EXPECT_TRUE(ra.count(rel)) << rel << " only in " << b;
}

std::string study_args(const fs::path& out) {
  return "study " + kCases + "/tiny_mpi_study --no-figures --cache " + test::bed_cache().string() +
         " --out " + out.string();
}

TEST(Mpi, AStudyOnOneTwoAndThreeRanksWritesWhatOneProcessWrites) {
  const fs::path dir = test::scratch_dir("dem_mpi", "study");
  std::string log;
  ASSERT_EQ(test::run_dem(study_args(dir / "one") + " --quiet", &log), 0) << log;
  for (int ranks : {1, 2, 3}) {
    const fs::path out = dir / ("ranks" + std::to_string(ranks));
    ASSERT_EQ(run_mpi(ranks, study_args(out), &log), 0) << log;
    if (ranks > 1) {  // the work was spread, and the "after O" series reused the centre impact
      EXPECT_NE(log.find("mpi: 6 unit(s) done"), std::string::npos) << log;
      EXPECT_NE(log.find("P1_after_O-H2 impact_1: finished earlier, reused"), std::string::npos)
          << log;
    }
    expect_same_results(dir / "one", out);
  }
}

TEST(Mpi, ACalibrationOnThreeRanksFindsWhatOneProcessFinds) {
  const fs::path dir = test::scratch_dir("dem_mpi", "calibration");
  const std::string args = "calibrate " + kCases + "/tiny_calibration.toml --no-figures --quiet " +
                           "--set search.budget=6 --cache " + test::bed_cache().string();
  std::string log;
  ASSERT_EQ(test::run_dem(args + " --out " + (dir / "one").string(), &log), 0) << log;
  ASSERT_EQ(run_mpi(3, args + " --out " + (dir / "three").string(), &log), 0) << log;
  expect_same_results(dir / "one", dir / "three");  // calibration.json, report, best case
  // with replicas: the pool runs each evaluation's replicas on the ranks
  const std::string replicas =
      args + " --set search.budget=4 --set search.start_points=2 --set search.sensitivity_step=0" +
      " --set 'search.replicas=[\"bed.seed=7\", \"bed.seed=8\"]'";
  ASSERT_EQ(test::run_dem(replicas + " --out " + (dir / "one_r").string(), &log), 0) << log;
  ASSERT_EQ(run_mpi(3, replicas + " --out " + (dir / "three_r").string(), &log), 0) << log;
  expect_same_results(dir / "one_r", dir / "three_r");
  // the replicas' own runs too (results_of leaves the evaluations out: their layout is by key)
  int replica_runs = 0;
  for (const auto& e : fs::directory_iterator(dir / "one_r" / "evaluations"))
    for (const char* r : {"replica_1", "replica_2"}) {
      const fs::path rel = fs::path("evaluations") / e.path().filename() / r;
      ASSERT_TRUE(fs::exists(dir / "three_r" / rel)) << rel;
      expect_same_results(dir / "one_r" / rel, dir / "three_r" / rel);
      ++replica_runs;
    }
  EXPECT_GE(replica_runs, 4);
}

// The deepest contact of an impact (over the grain's radius, every kind), from its result file.
double deepest_contact(const fs::path& impact_toml) {
  std::istringstream in(read_file(impact_toml.string()));
  double deepest = 0.0;
  for (std::string line; std::getline(in, line);)
    if (line.rfind("deepest_", 0) == 0)
      deepest = std::max(deepest, std::stod(line.substr(line.find('=') + 1)));
  return deepest;
}

TEST(Mpi, AnUnstableSeriesIsRecordedAndTheOthersGoOnAsInOneProcess) {
  // A guard between the depths of the two heights' impacts (measured first, without a guard:
  // they depend on the bed this build prepared) stops the first (centre) impact of the deeper
  // height, which "P1 after O" shares: both of its series fail; the other height's finish.
  const fs::path dir = test::scratch_dir("dem_mpi", "unstable");
  const std::string base = "run " + kCases + "/tiny_pairs.toml --no-figures --quiet --cache " +
                           test::bed_cache().string();
  std::string log;
  ASSERT_EQ(
      test::run_dem(base + " --set run.max_overlap=20 --out " + (dir / "free").string(), &log), 0)
      << log;
  const auto depth = [&](const std::string& series, int k) {
    return deepest_contact(dir / "free" / series / ("impact_" + std::to_string(k) + ".toml"));
  };
  const double all_15 = std::max(
                   {depth("centre-H1.5", 1), depth("centre-H1.5", 2), depth("P1_after_O-H1.5", 2)}),
               all_2 = std::max(
                   {depth("centre-H2", 1), depth("centre-H2", 2), depth("P1_after_O-H2", 2)});
  const double first_15 = depth("centre-H1.5", 1), first_2 = depth("centre-H2", 1);
  ASSERT_TRUE(all_15 < first_2 || all_2 < first_15)
      << "no guard separates the heights: " << all_15 << " " << first_2 << " " << all_2 << " "
      << first_15;
  const double guard = all_15 < first_2 ? 0.5 * (all_15 + first_2) : 0.5 * (all_2 + first_15);
  std::ostringstream set;
  set.precision(17);
  set << " --set run.max_overlap=" << guard << " --out ";
  const std::string args = base + set.str();
  ASSERT_EQ(test::run_dem(args + (dir / "one").string(), &log), 4) << log;
  ASSERT_EQ(run_mpi(3, args + (dir / "three").string(), &log), 4) << log;
  expect_same_results(dir / "one", dir / "three");
  const std::string summary = read_file((dir / "three" / "summary.json").string());
  EXPECT_NE(summary.find("\"impacts_failed\" : 2"), std::string::npos) << summary;
  EXPECT_NE(summary.find("\"impacts_run\" : 3"), std::string::npos) << summary;
}

// The pids of this job's rank `rank` (from the environment mpirun gives it).
std::vector<pid_t> rank_pids(int rank, const std::string& marker) {
  std::vector<pid_t> pids;
  const std::string want = "OMPI_COMM_WORLD_RANK=" + std::to_string(rank);
  for (const auto& e : fs::directory_iterator("/proc")) {
    const std::string name = e.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    std::string env, cmd;
    try {
      env = read_file((e.path() / "environ").string());
      cmd = read_file((e.path() / "cmdline").string());
    } catch (const std::exception&) {
      continue;
    }
    std::replace(env.begin(), env.end(), '\0', '\n');
    if (cmd.find(marker) != std::string::npos &&
        (env.find("\n" + want + "\n") != std::string::npos))
      pids.push_back(pid_t(std::stoi(name)));
  }
  return pids;
}

std::size_t stored_impacts(const fs::path& store) {
  std::size_t n = 0;
  if (fs::exists(store))
    for (const auto& e : fs::recursive_directory_iterator(store))
      n += e.path().filename() == "state.ckpt";
  return n;
}

TEST(Mpi, ARankKilledMidRunThenTheJobRunAgainEndsWithTheSameResults) {
  const fs::path dir = test::scratch_dir("dem_mpi", "killed");
  const std::string args = "run " + kCases + "/tiny_pairs.toml --no-figures --cache " +
                           test::bed_cache().string() + " --set run.max_time=0.15 --out ";
  std::string log;
  ASSERT_EQ(test::run_dem(args + (dir / "one").string() + " --quiet", &log), 0) << log;
  const std::size_t total = stored_impacts(dir / "one" / "impacts");  // 6: two are shared
  const fs::path out = dir / "killed";
  const pid_t job = fork();
  if (job == 0) {
    const std::string cmd = mpirun_prefix(3) + args + out.string() + " --quiet > " +
                            (dir / "killed.log").string() + " 2>&1";
    execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  ASSERT_GT(job, 0);
  const auto t0 = std::chrono::steady_clock::now();
  bool killed = false;
  while (std::chrono::steady_clock::now() - t0 < std::chrono::seconds(120)) {
    if (stored_impacts(out / "impacts") >= 1) {
      for (pid_t p : rank_pids(1, out.string())) killed = ::kill(p, SIGKILL) == 0 || killed;
      if (killed) break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  int status = 0;
  waitpid(job, &status, 0);
  ASSERT_TRUE(killed) << read_file((dir / "killed.log").string());
  EXPECT_FALSE(WIFEXITED(status) && WEXITSTATUS(status) == 0);  // the job went down with it
  const std::size_t before = stored_impacts(out / "impacts");
  ASSERT_LT(before, total) << "the job finished before the kill: nothing was left to resume";
  ASSERT_EQ(run_mpi(2, args + out.string(), &log), 0) << log;
  EXPECT_NE(log.find("finished earlier, reused"), std::string::npos) << log;
  expect_same_results(dir / "one", out, /*resumed=*/true);
}

}  // namespace
}  // namespace dem
