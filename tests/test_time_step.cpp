// The critical time-step estimate and the refusal of a step above it.
#include <gtest/gtest.h>

#include <cmath>

#include "engine/simulation.hpp"
#include "support.hpp"

namespace dem {
namespace {

TEST(TimeStep, EstimateIsSqrtMassOverStiffness) {
  SimulationConfig c;
  c.domain = {{0, 0, 0}, {1, 1, 1}};
  Simulation sim(c);
  sim.set_contact(0, 0, PairParams::given(2e6, 2e5, 0.5));
  sim.add_sphere({{0.5, 0.5, 0.5}, {}, {}, 0.03, 2600, 0});
  sim.add_sphere({{0.2, 0.5, 0.5}, {}, {}, 0.06, 2600, 0});
  const double m = 2600 * 4.0 / 3.0 * M_PI * std::pow(0.03, 3);
  EXPECT_NEAR(sim.critical_time_step(), std::sqrt(m / 2e6), 1e-12);
}

TEST(TimeStep, StepAboveTheEstimateIsRefusedWithAReason) {
  SimulationConfig c;
  c.domain = {{0, 0, 0}, {1, 1, 1}};
  c.time_step = 1e-3;
  Simulation sim(c);
  sim.set_contact(0, 0, PairParams::given(2e6, 2e5, 0.5));
  sim.add_sphere({{0.5, 0.5, 0.5}, {}, {}, 0.03, 2600, 0});
  try {
    sim.step();
    FAIL() << "a step 2.6x the critical estimate was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("above the stability limit"), std::string::npos)
        << e.what();
  }
  SimulationConfig forced = c;
  forced.allow_unstable_time_step = true;
  Simulation sim2(forced);
  sim2.set_contact(0, 0, PairParams::given(2e6, 2e5, 0.5));
  sim2.add_sphere({{0.5, 0.5, 0.5}, {}, {}, 0.03, 2600, 0});
  EXPECT_NO_THROW(sim2.step());
}

TEST(TimeStep, DeformabilityEstimateUsesTheWallStiffness) {
  SimulationConfig c;
  c.domain = {{0, 0, 0}, {1, 1, 1}};
  Simulation sim(c);
  sim.set_contact(0, 0, PairParams::deformability(30e6, 10, 0.5));
  sim.add_sphere({{0.5, 0.5, 0.5}, {}, {}, 0.03, 2600, 0});
  const double m = 2600 * 4.0 / 3.0 * M_PI * std::pow(0.03, 3);
  EXPECT_NEAR(sim.critical_time_step(), std::sqrt(m / (M_PI * 0.03 * 30e6)),
              1e-12);  // kn = pi r E*
}

}  // namespace
}  // namespace dem

namespace dem {
namespace {

TEST(Observers, CalledAtTheirIntervalWithTheCurrentState) {
  SimulationConfig c;
  c.domain = {{0, 0, 0}, {1, 1, 1}};
  c.time_step = 1e-4;
  Simulation sim(c);
  sim.set_contact(0, 0, PairParams::given(2e6, 2e5, 0.5));
  const auto id = sim.add_sphere({{0.5, 0.5, 0.5}, {}, {}, 0.03, 2600, 0});
  std::vector<std::uint64_t> seen;
  std::vector<double> heights;
  sim.add_observer(25, [&](const Simulation& s) {
    seen.push_back(s.steps());
    heights.push_back(s.position(id).z);
  });
  EXPECT_THROW(sim.add_observer(0, [](const Simulation&) {}), Error);
  sim.step(100);
  EXPECT_EQ(seen, (std::vector<std::uint64_t>{25, 50, 75, 100}));
  EXPECT_NEAR(heights.back(), 0.5 - 0.5 * 9.8 * 0.01 * 0.01, 1e-9);  // free fall for 0.01 s
}

// A rock falling into a small bed, watched in every step (as an impact is): the watcher sees the
// rock at the step's end, `look` the whole state where asked, and the run stops where the watcher
// says. All of it bitwise as stepping one step at a time and reading after each; the steps in
// between keep the fused kick and drift.
struct Watched {
  std::vector<double> rock;      // per step: time, height, velocity, sand force, deepest grain
  std::vector<double> looks;     // per look: the steps, and every grain's state
  std::vector<double> gathered;  // per step: what its gather measured (deepest contacts)
  std::vector<double> end;       // the state at the end, and 200 steps after
};
Watched watched_fall(bool one_step_at_a_time) {
  SimulationConfig c;
  c.domain = {{0, 0, 0}, {0.3, 0.3, 0.6}};
  c.time_step = 5e-5;
  c.skin = 0.004;
  c.particle_block = 128;
  c.materials = 2;
  c.threads = 2;
  Simulation sim(c);
  sim.set_contact(0, 0, PairParams::given(2e4, 2e3, 0.5, 0.2, 0.2));
  sim.set_contact(0, 1, PairParams::given(2e4, 2e3, 0.5, 0.2, 0.2));
  sim.set_contact(1, 1, PairParams::given(2e4, 2e3, 0.5));
  sim.add_box_walls(c.domain, true);
  for (const auto& s : test::lattice_spheres(600, c.domain, 0.01, 0.02, 5)) sim.add_sphere(s);
  sim.set_local_damping(0.3);
  sim.step(10000);  // settled
  double top = 0.0;
  for (std::size_t i = 0; i < sim.particle_count(); ++i)
    top = std::max(top, sim.particles().z[i] + sim.particles().radius[i]);
  const BodyId rock =
      sim.add_large_sphere({{0.15, 0.15, top + 0.051}, {0.1, 0, -2.0}, {}, 0.05, 1.0, 1});
  Watched w;
  const std::uint64_t start = sim.steps();
  // what a step's gather measured: read after it, or (watched) at the next step's watcher
  const auto gathered = [&](const Simulation& s) {
    const OverlapDepths d = s.overlap_depths();
    w.gathered.insert(w.gathered.end(), {d.sand_sand, d.sand_wall});
  };
  const auto watch = [&](const Simulation& s) {
    if (!one_step_at_a_time && s.steps() - start > 1) gathered(s);  // the step before's
    const LargeBody& b = s.body(rock);
    w.rock.insert(w.rock.end(), {s.time(), b.position.z, b.velocity.z, b.sand_force.z,
                                 s.overlap_depths().sand_body});  // (the bodies' phase's)
    const std::uint64_t k = s.steps() - start;
    if (k == 1500) return Simulation::Watch::stop;
    return k % 7 == 0 || k == 2 ? Simulation::Watch::look : Simulation::Watch::go_on;
  };
  const auto look = [&](const Simulation& s) {
    if (!one_step_at_a_time && s.steps() - start == 1500) gathered(s);  // the last step's
    w.looks.push_back(double(s.steps()));
    const auto st = test::state_by_id(s);
    w.looks.insert(w.looks.end(), st.begin(), st.end());
  };
  if (one_step_at_a_time) {
    for (;;) {
      sim.step(1);
      gathered(sim);
      const Simulation::Watch a = watch(sim);
      if (a != Simulation::Watch::go_on) look(sim);
      if (a == Simulation::Watch::stop) break;
    }
  } else {
    EXPECT_EQ(sim.step(100000, watch, look), 1500u);
  }
  w.end = test::state_by_id(sim);
  sim.step(200);
  const auto later = test::state_by_id(sim);
  w.end.insert(w.end.end(), later.begin(), later.end());
  EXPECT_GT(sim.body(rock).sand_force.z, 1e-3) << "the sand must carry the rock";
  return w;
}

TEST(Observers, WatchedStepsAreBitwiseThoseOfSingleSteps) {
  const Watched single = watched_fall(true), watched = watched_fall(false);
  ASSERT_EQ(single.rock.size(), 5u * 1500u);
  EXPECT_EQ(single.rock, watched.rock);
  EXPECT_EQ(single.looks, watched.looks);
  ASSERT_EQ(single.gathered.size(), 2u * 1500u);
  EXPECT_EQ(single.gathered, watched.gathered);
  EXPECT_EQ(single.end, watched.end);
}

}  // namespace
}  // namespace dem

namespace dem {
namespace {

TEST(Instability, ForcedOversizedStepStopsWithAMessageNotNaNs) {
  // Under the default guard (1.0) and under the paper's cases' (1.5, raised for the deep but
  // stable contacts of repeated 50 m impacts) a run that diverges is stopped at its first step.
  for (const double guard : {1.0, 1.5}) {
    SimulationConfig c;
    c.domain = {{0, 0, 0}, {1, 1, 1}};
    c.gravity = {0, 0, 0};
    c.time_step = 3e-3;  // ~8x the critical estimate (3.8e-4 s), forced
    c.allow_unstable_time_step = true;
    c.max_overlap_fraction = guard;
    Simulation sim(c);
    sim.set_contact(0, 0, PairParams::given(2e6, 2e5, 0.5));
    sim.add_box_walls(c.domain, false);
    for (int k = 0; k < 20; ++k)  // a row of overlapping spheres
      sim.add_sphere({{0.1 + 0.04 * k, 0.5, 0.5}, {}, {}, 0.03, 2600, 0});
    try {
      for (int s = 0; s < 5000; ++s) sim.step();
      FAIL() << "an unstable run was not stopped under the guard " << guard;
    } catch (const Error& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find("unstable: at step"), std::string::npos) << m;
      EXPECT_NE(m.find("particle id"), std::string::npos) << m;
      EXPECT_NE(m.find("time step"), std::string::npos) << m;
    }
  }
}

}  // namespace
}  // namespace dem

namespace dem {
namespace {

// The overlap guard covers every contact type: a grain driven through a soft wall, or deep into
// a large body, stops the run with a message naming the contact. Before: only sand-sand overlaps
// were compared, and these runs went on (the wall here lies inside the domain, so the
// out-of-domain guard does not see the grain either).
std::string stop_message(bool into_body) {
  SimulationConfig c;
  c.domain = {{-1, -1, -1}, {1, 1, 1}};
  c.gravity = {0, 0, 0};
  c.time_step = 1e-4;
  c.materials = 2;
  Simulation sim(c);
  sim.set_contact(0, 0, PairParams::given(2e6, 2e5, 0.5));
  sim.set_contact(0, 1, PairParams::given(1e3, 1e2, 0.5));  // soft: the grain goes deep
  sim.set_contact(1, 1, PairParams::given(2e6, 2e5, 0.5));
  if (into_body)
    sim.add_large_sphere({{0, 0, -0.5}, {}, {}, 0.4, 100.0, 1, true});
  else
    sim.add_plane({{0, 0, -0.1}, {0, 0, 1}, 1});
  sim.add_sphere({{0.6, 0.6, 0.6}, {}, {}, 0.05, 2600, 0});  // a bystander
  sim.add_sphere({{0, 0, -0.04}, {0, 0, -5}, {}, 0.05, 2600, 0});
  try {
    sim.step(2000);  // the grain would stop at an overlap of 0.18 m, 3.7 r
  } catch (const Error& e) {
    return e.what();
  }
  return "not stopped";
}

TEST(Instability, AGrainThroughAWallIsStopped) {
  const std::string m = stop_message(false);
  EXPECT_NE(m.find("unstable: at step"), std::string::npos) << m;
  EXPECT_NE(m.find("overlaps wall 0 by"), std::string::npos) << m;
  EXPECT_NE(m.find("run.max_overlap"), std::string::npos) << m;  // says how to go on
}

TEST(Instability, AGrainDeepInALargeBodyIsStopped) {
  const std::string m = stop_message(true);
  EXPECT_NE(m.find("unstable: at step"), std::string::npos) << m;
  EXPECT_NE(m.find("overlaps large body 0 by"), std::string::npos) << m;
}

}  // namespace
}  // namespace dem
