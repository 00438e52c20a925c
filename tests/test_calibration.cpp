// `dem calibrate` on the tiny bed: targets made by the engine itself at a known sand damping
// are recovered from another start; a second run reuses every evaluation and gives the same
// result; an unstable evaluation is recorded as a failure and the search goes on; bad
// calibration files are refused with the file, the key and what was expected. And the new
// impact observables: the sand's force apart from the walls', penetration at the peak.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "cases/lib/calibrate.hpp"
#include "cases/lib/impact.hpp"
#include "dem_cli.hpp"
#include "engine/checkpoint.hpp"
#include "engine/errors.hpp"
#include "engine/files.hpp"

namespace fs = std::filesystem;

namespace dem {
namespace {

const std::string kCases = DEM_TEST_CASES;

fs::path scratch(const std::string& name) {
  return test::scratch_dir("dem_calibration", name);
}
fs::path cache() {
  return test::bed_cache();
}
int run(const std::string& args, std::string* output = nullptr) {
  return test::run_dem(args, output);
}

// The first impact's results of a `dem run` output directory.
cases::ImpactResult first_impact(const fs::path& out) {
  const fs::path f = out / "centre-H2" / "impact_1.toml";
  return cases::impact_result_from_toml(read_file(f.string()), f.string());
}

std::string num(double v) {
  std::ostringstream m;
  m.precision(17);
  m << v;
  return m.str();
}

// The target values of tiny_calibration.toml, measured now at local damping 0.3.
std::string targets_at_03(const fs::path& dir) {
  const fs::path ref = dir / "reference";
  std::string log;
  EXPECT_EQ(run("run " + kCases + "/tiny_single.toml --quiet --no-figures --cache " +
                    cache().string() + " --out " + ref.string(),
                &log),
            0)
      << log;
  const cases::ImpactResult r = first_impact(ref);
  return "--set 'target=[{height=2.0,observable=\"peak_force_kN\",value=" + num(r.peak_force_kN) +
         "},{height=2.0,observable=\"max_penetration_m\",value=" + num(r.max_penetration_m) + "}]'";
}

// A calibration.json without its wall-clock lines (wall_s, reused): what a rerun must repeat.
std::string without_wall_clock(const std::string& text) {
  std::istringstream lines(text);
  std::string line, kept;
  while (std::getline(lines, line))
    if (line.find("wall_s") == std::string::npos && line.find("reused") == std::string::npos)
      kept += line + "\n";
  return kept;
}

double best_damping(const fs::path& out) {
  const std::string text = read_file((out / "best_case.toml").string());
  const auto at = text.find("local_damping = ");
  EXPECT_NE(at, std::string::npos) << text;
  return std::stod(text.substr(at + 16));
}

TEST(Calibration, RecoversTheDampingThatMadeItsTargets) {
  const fs::path dir = scratch("recover");
  const std::string targets = targets_at_03(dir);
  const std::string cmd = "calibrate " + kCases + "/tiny_calibration.toml --no-figures --cache " +
                          cache().string() + " --out " + (dir / "cal").string() + " " + targets;
  std::string log;
  ASSERT_EQ(run(cmd, &log), 0) << log;
  const double found = best_damping(dir / "cal");
  std::printf("recovered local damping %.4f (made at 0.3, started at 0.7)\n", found);
  EXPECT_NEAR(found, 0.3, 0.02) << log;
  // report, json and the best case file are there; the best case runs as a case
  EXPECT_TRUE(fs::exists(dir / "cal" / "report.md"));
  const std::string json = read_file((dir / "cal" / "calibration.json").string());
  EXPECT_NE(json.find("\"evaluations\""), std::string::npos);
  EXPECT_NE(read_file((dir / "cal" / "report.md").string()).find("## Sensitivity"),
            std::string::npos);
  ASSERT_EQ(
      run("run " + (dir / "cal" / "best_case.toml").string() + " --quiet --no-figures --cache " +
              cache().string() + " --out " + (dir / "best").string(),
          &log),
      0)
      << log;
  // Run again: every evaluation is stored, the same best reading comes out.
  const std::string first_json = json;
  ASSERT_EQ(run(cmd, &log), 0) << log;
  EXPECT_NE(log.find("(stored)"), std::string::npos) << log;
  EXPECT_EQ(log.find("objective") != std::string::npos, true);
  EXPECT_DOUBLE_EQ(best_damping(dir / "cal"), found);
  // (wall-clock fields aside, the record of evaluations is the same)
  EXPECT_EQ(without_wall_clock(read_file((dir / "cal" / "calibration.json").string())),
            without_wall_clock(first_json));
}

// Replicas: each evaluation runs the case once per replica (here two packings of the tiny bed,
// bed seeds 7 and 8) and scores each target on the replicas' mean; a replica's run is the case
// run with that override, and a bad replica is refused before any run.
TEST(Calibration, ReplicasScoreTheMeanOfTheirRuns) {
  const fs::path dir = scratch("replicas");
  const std::string cmd = "calibrate " + kCases + "/tiny_calibration.toml --no-figures --cache " +
                          cache().string() + " --out " + (dir / "cal").string() +
                          " --set 'search.replicas=[\"bed.seed=7\", \"bed.seed=8\"]'" +
                          " --set search.budget=1 --set search.start_points=0" +
                          " --set search.sensitivity_step=0";
  std::string log;
  ASSERT_EQ(run(cmd, &log), 0) << log;
  // the one evaluation (the start, local damping 0.7) and its two runs
  fs::path eval;
  for (const auto& e : fs::directory_iterator(dir / "cal" / "evaluations")) eval = e.path();
  ASSERT_TRUE(fs::exists(eval / "replica_1")) << eval;
  ASSERT_TRUE(fs::exists(eval / "replica_2")) << eval;
  const cases::ImpactResult a = first_impact(eval / "replica_1");
  const cases::ImpactResult b = first_impact(eval / "replica_2");
  EXPECT_NE(a.peak_force_kN, b.peak_force_kN) << "two packings, two results";
  // replica 2 is the case run on the bed of seed 8
  const fs::path alone = dir / "seed8";
  ASSERT_EQ(
      run("run " + kCases + "/tiny_single.toml --quiet --no-figures --cache " + cache().string() +
              " --set contact.local_damping=0.7 --set bed.seed=8 --out " + alone.string(),
          &log),
      0)
      << log;
  EXPECT_EQ(first_impact(alone).peak_force_kN, b.peak_force_kN);
  // the evaluation's simulated values are the replicas' means
  const std::string probe = (dir / "simulated.txt").string();
  ASSERT_EQ(std::system(
                ("/usr/bin/python3 -c \"import json; e=json.load(open('" +
                 (dir / "cal" / "calibration.json").string() +
                 "'))['evaluations'][0]; print('%.17g %.17g' % tuple(e['simulated']))\" > " + probe)
                    .c_str()),
            0);
  std::istringstream in(read_file(probe));
  double force = 0, penetration = 0;
  in >> force >> penetration;
  EXPECT_NEAR(force, 0.5 * (a.peak_force_kN + b.peak_force_kN), 1e-9 * force);
  EXPECT_NEAR(penetration, 0.5 * (a.max_penetration_m + b.max_penetration_m), 1e-9 * penetration);
  EXPECT_NE(read_file((dir / "cal" / "report.md").string()).find("mean of 2 replicas"),
            std::string::npos);
  // run again: stored (both replicas in the one record), read back to the same scores
  const std::string first_json = read_file((dir / "cal" / "calibration.json").string());
  ASSERT_EQ(run(cmd, &log), 0) << log;
  EXPECT_NE(log.find("(stored)"), std::string::npos) << log;
  EXPECT_EQ(without_wall_clock(read_file((dir / "cal" / "calibration.json").string())),
            without_wall_clock(first_json));
  // a replica the case refuses
  const int rc = run("calibrate " + kCases + "/tiny_calibration.toml --no-figures --cache " +
                         cache().string() + " --out " + (dir / "bad").string() +
                         " --set 'search.replicas=[\"bed.no_such_key=1\"]'",
                     &log);
  EXPECT_NE(rc, 0);
  EXPECT_NE(log.find("search.replicas"), std::string::npos) << log;
  EXPECT_NE(log.find("no_such_key"), std::string::npos) << log;
  // and one that would override the searched parameter
  EXPECT_NE(run("calibrate " + kCases + "/tiny_calibration.toml --no-figures --cache " +
                    cache().string() + " --out " + (dir / "bad2").string() +
                    " --set 'search.replicas=[\"contact.local_damping=0.5\"]'",
                &log),
            0);
  EXPECT_NE(log.find("sets the searched parameter 'contact.local_damping'"), std::string::npos)
      << log;
}

TEST(Calibration, AnUnstableEvaluationIsAFailureAndTheSearchGoesOn) {
  const fs::path dir = scratch("unstable");
  // A guard so tight that the rock's first contacts trip it at the high end of the range.
  std::string log;
  const int rc = run("calibrate " + kCases + "/tiny_calibration.toml --no-figures --cache " +
                         cache().string() + " --out " + (dir / "cal").string() +
                         " --set 'parameter=[{key=\"run.max_overlap\",bounds=[0.0001,0.5]," +
                         "start=0.0001}]' --set search.budget=3 --set search.start_points=2",
                     &log);
  ASSERT_EQ(rc, 0) << log;
  EXPECT_NE(log.find("FAILED"), std::string::npos) << log;
  const std::string json = read_file((dir / "cal" / "calibration.json").string());
  EXPECT_NE(json.find("\"failed\" : true"), std::string::npos) << json;
  EXPECT_NE(json.find("overlap"), std::string::npos) << json;  // the guard's message is kept
}

TEST(Calibration, BadFilesAreRefusedWithThePlace) {
  const fs::path dir = scratch("bad");
  const std::string base = "calibrate " + kCases + "/tiny_calibration.toml --no-figures --out " +
                           (dir / "x").string() + " --set ";
  struct Case {
    std::string set, expect;
  };
  for (const Case& c : std::vector<Case>{
           {"search.budgt=3", "search.budgt"},
           {"search.algorithm=magic", "bobyqa"},
           {"'parameter=[{key=\"contact.frction\",bounds=[0.1,0.5]}]'", "frction"},
           {"'parameter=[{key=\"contact.local_damping\",bounds=[0.5,0.1]}]'", "low < high"},
           {"'parameter=[{key=\"contact.local_damping\",bounds=[0.1,1.5]}]'", "local_damping"},
           {"'target=[{height=7.0,value=1.0}]'", "H = 7"},
           {"'target=[{height=2.0,observable=\"peak_forse_kN\",value=1.0}]'", "peak_forse_kN"},
           {"'target=[{height=2.0,impact=4,value=1.0}]'", "impact"},
       }) {
    std::string log;
    EXPECT_EQ(run(base + c.set, &log), 2) << c.set << "\n" << log;
    EXPECT_NE(log.find(c.expect), std::string::npos) << c.set << "\n" << log;
    EXPECT_NE(log.find("tiny_calibration.toml"), std::string::npos) << c.set << "\n" << log;
  }
}

TEST(ImpactEnd, ARockThatReboundsFallsBackUnlessTheReboundEndsTheImpact) {
  const fs::path dir = scratch("rebound");
  const std::string base = "run " + kCases + "/tiny_single.toml --quiet --no-figures --cache " +
                           cache().string() + " --set run.max_time=0.5 --set run.rest_speed=0.02";
  std::string log;
  ASSERT_EQ(run(base + " --out " + (dir / "left").string(), &log), 0) << log;
  const cases::ImpactResult left = first_impact(dir / "left");
  ASSERT_EQ(run(base + " --set run.end_on_rebound=false --out " + (dir / "back").string(), &log), 0)
      << log;
  const cases::ImpactResult back = first_impact(dir / "back");
  std::printf("rebound %.3f m/s: ended by '%s' at %.3f s; falling back: '%s' at %.3f s\n",
              left.rebound_speed_m_s, left.ended_by.c_str(), left.end_time_s, back.ended_by.c_str(),
              back.end_time_s);
  EXPECT_GT(left.rebound_speed_m_s, 0.1);  // the rock on this bed does rebound
  EXPECT_EQ(left.ended_by, "left the bed");
  EXPECT_NE(back.ended_by, "left the bed");
  EXPECT_GT(back.end_time_s, left.end_time_s);
  EXPECT_EQ(back.peak_force_kN, left.peak_force_kN);  // the same impact until the rebound
  // (falling back, this small rock may roll to a side wall: recorded apart, never as impact force)
  EXPECT_EQ(cases::impact_observable(back, "touched_wall") > 0.0, back.peak_wall_force_kN > 0.0);
}

TEST(Calibration, ObjectiveIsTheWeightedRmsOfRelativeErrors) {
  std::vector<cases::CalibrationTarget> t(2);
  t[0].value = 100.0, t[0].weight = 1.0;
  t[1].value = 0.0, t[1].weight = 3.0;  // a zero target: absolute error
  EXPECT_DOUBLE_EQ(cases::calibration_objective(t, {110.0, 0.0}, 10.0), std::sqrt(0.01 / 4.0));
  EXPECT_DOUBLE_EQ(cases::calibration_objective(t, {100.0, 0.5}, 10.0), std::sqrt(0.75 / 4.0));
  EXPECT_DOUBLE_EQ(cases::calibration_objective(t, {NAN, 0.0}, 10.0), std::sqrt(100.0 / 4.0));
}

}  // namespace
}  // namespace dem
