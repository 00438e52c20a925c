// The units that `mpirun dem ...` spreads over ranks (work_units.hpp): the scheduler hands out
// only units whose dependencies finished, lowest first; the plan of a case has one bed unit
// shared by the cases on that bed, and an "after O" series waits for the centre series whose
// first impact it reuses; a unit travels as text and back unchanged; an unstable impact is
// stored as such and read back, not run again (so whichever process assembles the results
// reports the same failure).
#include <gtest/gtest.h>

#include <filesystem>

#include "cases/lib/series.hpp"
#include "cases/lib/work_units.hpp"
#include "dem_cli.hpp"
#include "engine/errors.hpp"
#include "engine/files.hpp"

namespace fs = std::filesystem;

namespace dem {
namespace {

const std::string kCases = DEM_TEST_CASES;
using cases::Scheduler;
using After = std::vector<std::vector<std::size_t>>;

TEST(Scheduler, HandsOutOnlyReadyUnitsLowestFirst) {
  // 0: bed; 1, 2: series on it; 3 waits for 1 (shares its first impact).
  Scheduler s(After{{}, {0}, {0}, {0, 1}});
  EXPECT_EQ(s.take(), 0u);
  EXPECT_FALSE(s.take().has_value());  // everything else waits for the bed
  s.finish(0);
  EXPECT_EQ(s.take(), 1u);
  EXPECT_EQ(s.take(), 2u);
  EXPECT_FALSE(s.take().has_value());  // 3 waits for 1
  EXPECT_EQ(s.running(), 2u);
  s.finish(2);
  EXPECT_FALSE(s.take().has_value());
  s.finish(1);
  EXPECT_EQ(s.take(), 3u);
  EXPECT_FALSE(s.all_finished());
  s.finish(3);
  EXPECT_TRUE(s.all_finished());
  EXPECT_EQ(s.running(), 0u);
}

TEST(Scheduler, TheLongestReadyUnitGoesFirst) {
  // bed; three series of equal bounds at 10, 50 and 30 m; one short series at 50 m
  Scheduler s(After{{}, {0}, {0}, {0}, {0}},
              {{0.0, 0.0}, {1.0, 10.0}, {1.0, 50.0}, {1.0, 30.0}, {0.5, 50.0}});
  EXPECT_EQ(s.take(), 0u);
  s.finish(0);
  EXPECT_EQ(s.take(), 2u);  // the same bound: the highest drop first
  EXPECT_EQ(s.take(), 3u);
  EXPECT_EQ(s.take(), 1u);
  EXPECT_EQ(s.take(), 4u);  // the shortest bound last
}

TEST(Scheduler, AUnitFinishedBeforeItRanReleasesItsDependents) {
  Scheduler s(After{{}, {0}});
  s.finish(0);  // run by an earlier batch
  EXPECT_EQ(s.take(), 1u);
  EXPECT_THROW(Scheduler(After{{1}, {}}), Error);  // a unit may only wait for an earlier one
}

TEST(WorkUnits, ThePlanSharesTheBedAndTheCentreImpacts) {
  const fs::path out = test::scratch_dir("dem_units", "plan");
  cases::CaseRequest pairs{kCases + "/tiny_pairs.toml",
                           {},
                           (out / "pairs").string(),
                           (out / "impacts").string(),
                           test::bed_cache().string(),
                           "",
                           1};
  cases::CaseRequest single = pairs;
  single.case_file = kCases + "/tiny_single.toml", single.out_dir = (out / "single").string();
  cases::CaseRequest bad = pairs;
  bad.case_file = kCases + "/no_such_case.toml";
  const cases::UnitGraph g = cases::plan_units({pairs, single, bad});
  // bed; centre H1.5, centre H2, after-O H1.5, after-O H2; the single case's one series
  ASSERT_EQ(g.units.size(), 6u);
  EXPECT_EQ(g.units[0].kind, cases::WorkUnit::Kind::bed);
  for (std::size_t u = 1; u < 6; ++u) EXPECT_EQ(g.units[u].kind, cases::WorkUnit::Kind::series);
  using V = std::vector<std::size_t>;
  EXPECT_EQ(g.after[1], V{0});
  EXPECT_EQ(g.after[2], V{0});
  EXPECT_EQ(g.after[3], (V{0, 1}));  // after O at 1.5 m reuses the centre's first impact
  EXPECT_EQ(g.after[4], (V{0, 2}));
  EXPECT_EQ(g.after[5], V{0});  // other settings: nothing shared but the bed
  EXPECT_EQ(g.units[3].label, "tiny-pairs / P1_after_O-H1.5");
  EXPECT_EQ(g.units[3].job, 2u);
  ASSERT_EQ(g.refused.size(), 1u);  // its own run says why
  EXPECT_NE(g.refused[0].find("no_such_case"), std::string::npos);
}

TEST(WorkUnits, AUnitAndAnOutcomeTravelAsTextUnchanged) {
  cases::WorkUnit u;
  u.kind = cases::WorkUnit::Kind::series;
  u.request = {
      "/a/case \"x\".toml", {"heights=[10]", "contact.friction=0.3"}, "/o", "/o/s", "/c", "", 3};
  u.job = 7, u.label = "c / centre-H10", u.key = cases::series_unit_key("/o", 7);
  const cases::WorkUnit v = cases::WorkUnit::from_text(u.to_text());
  EXPECT_EQ(v.request.case_file, u.request.case_file);
  EXPECT_EQ(v.request.overrides, u.request.overrides);
  EXPECT_EQ(v.request.out_dir, "/o");
  EXPECT_EQ(v.request.store_dir, "/o/s");
  EXPECT_EQ(v.request.threads, 3);
  EXPECT_EQ(v.job, 7u);
  EXPECT_EQ(v.key, u.key);
  cases::UnitOutcome o;
  o.ok = false, o.message = "impact_2: unstable";
  o.counts = {3, 1, 1, 123456789012345ull, 987654321098765ull, 1.5};
  const cases::UnitOutcome p = cases::UnitOutcome::from_text(o.to_text());
  EXPECT_FALSE(p.ok);
  EXPECT_EQ(p.message, o.message);
  EXPECT_EQ(p.counts.impacts_run, 3u);
  EXPECT_EQ(p.counts.steps, 123456789012345ull);
  EXPECT_EQ(p.counts.particle_steps, 987654321098765ull);
  EXPECT_THROW(cases::WorkUnit::from_text("kind = "), Error);
}

TEST(WorkUnits, AnUnstableImpactIsStoredAndReadBackNotRunAgain) {
  const fs::path out = test::scratch_dir("dem_units", "unstable");
  const std::string cmd = "run " + kCases + "/tiny_single.toml --no-figures --cache " +
                          test::bed_cache().string() + " --out " + out.string() +
                          " --set run.max_overlap=0.0001";
  std::string first, second;
  EXPECT_EQ(test::run_dem(cmd, &first), 4) << first;  // 4: a series stopped on an unstable impact
  EXPECT_EQ(test::run_dem(cmd, &second), 4) << second;
  EXPECT_NE(second.find("(stored; delete"), std::string::npos) << second;
  EXPECT_EQ(second.find("steps/s"), std::string::npos) << second;  // nothing simulated
  const std::string summary = read_file((out / "summary.json").string());
  EXPECT_NE(summary.find("\"impacts_failed\" : 1"), std::string::npos) << summary;
  EXPECT_NE(summary.find("overlap"), std::string::npos) << summary;  // the guard's message
  // The guard is not part of the impact's key: under another guard the record is not reused.
  std::string third;
  EXPECT_EQ(test::run_dem(cmd + " --set run.max_overlap=0.5", &third), 0) << third;
  EXPECT_EQ(third.find("(stored; delete"), std::string::npos) << third;
}

}  // namespace
}  // namespace dem
