// The critical time-step estimate and the refusal of a step above it.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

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
  SimulationConfig c;
  c.domain = {{0, 0, 0}, {1, 1, 1}};
  c.gravity = {0, 0, 0};
  c.time_step = 3e-3;  // ~8x the critical estimate (3.8e-4 s), forced
  c.allow_unstable_time_step = true;
  Simulation sim(c);
  sim.set_contact(0, 0, PairParams::given(2e6, 2e5, 0.5));
  sim.add_box_walls(c.domain, false);
  for (int k = 0; k < 20; ++k)  // a row of overlapping spheres
    sim.add_sphere({{0.1 + 0.04 * k, 0.5, 0.5}, {}, {}, 0.03, 2600, 0});
  try {
    for (int s = 0; s < 5000; ++s) sim.step();
    FAIL() << "an unstable run was not stopped";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("unstable: at step"), std::string::npos) << m;
    EXPECT_NE(m.find("particle id"), std::string::npos) << m;
    EXPECT_NE(m.find("time step"), std::string::npos) << m;
  }
}

// What the guard's value decides. A grain resting on a soft wall (kn = 222.6 N/m: its weight
// holds it 1.2 r deep) is a deep but stable contact, which the paper's cases' 1.5 lets run and
// the default 1.0 stops. A grain squeezed 0.5 r deep between two such walls, nudged 1e-6 r off
// centre, at 1.5x the critical step: its offset grows ~4x at every step, and the overlap guard
// stops it under 1.0 (step 9) and under 1.5 (step 10): a divergence passes any guard within a
// step or two. No domain guard here: the overlap guard alone.
constexpr double kGrainRadius = 0.05, kGrainMass = 2600 * 4.0 / 3.0 * std::numbers::pi *
                                                   kGrainRadius * kGrainRadius * kGrainRadius;
constexpr double kWallStiffness = kGrainMass * 9.81 / (1.2 * kGrainRadius);  // 1.2 r at rest

SimulationConfig soft_wall_config(double guard, double dt, Vec3d gravity) {
  SimulationConfig c;
  c.domain = {{-1, -1, -1}, {1, 1, 1}};
  c.gravity = gravity;
  c.time_step = dt;
  c.allow_unstable_time_step = true;  // (only the divergent run's is above the estimate)
  c.stop_outside_domain = false;
  c.local_damping = 0.7;  // PFC's default: the stable grain comes to rest
  c.materials = 2;
  c.max_overlap_fraction = guard;
  return c;
}

void add_soft_floor(Simulation& sim) {
  const PairParams soft = PairParams::given(kWallStiffness, 0.1 * kWallStiffness, 0.5);
  sim.set_contact(0, 0, soft), sim.set_contact(0, 1, soft), sim.set_contact(1, 1, soft);
  sim.add_plane({{0, 0, 0}, {0, 0, 1}, 1});
}

std::string stop_of(Simulation& sim, int steps) {
  try {
    sim.step(steps);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

int stop_step(const std::string& m) {  // "unstable: at step N ..."
  const auto at = m.find("at step ");
  return at == std::string::npos ? -1 : std::stoi(m.substr(at + 8));
}

TEST(Instability, ADeepStableContactRunsUnderTheRaisedGuardOnly) {
  const double critical = std::sqrt(kGrainMass / kWallStiffness);  // 0.078 s
  for (const double guard : {1.5, 1.0}) {                          // from 1.1 r deep, at rest
    Simulation sim(soft_wall_config(guard, 0.25 * critical, {0, 0, -9.81}));
    add_soft_floor(sim);
    sim.add_sphere({{0, 0, -0.1 * kGrainRadius}, {}, {}, kGrainRadius, 2600, 0});
    const std::string m = stop_of(sim, 4000);
    if (guard == 1.5) {  // it sinks to 1.2 r and rests there
      EXPECT_EQ(m, "");
      EXPECT_NEAR((kGrainRadius - sim.particles().z[0]) / kGrainRadius, 1.2, 0.01);
      EXPECT_LT(std::abs(sim.particles().vz[0]), 1e-3);
    } else {  // stopped, the contact named with the limit
      EXPECT_NE(m.find("overlaps wall 0 by 1.1"), std::string::npos) << m;
      EXPECT_NE(m.find("(limit 1)"), std::string::npos) << m;
    }
  }
}

TEST(Instability, ADivergingContactIsStoppedUnderEitherGuard) {
  const double critical = std::sqrt(kGrainMass / kWallStiffness);
  int steps[2] = {};
  for (int k = 0; k < 2; ++k) {
    const double guard = k == 0 ? 1.0 : 1.5;
    Simulation sim(soft_wall_config(guard, 1.5 * critical, {0, 0, 0}));
    add_soft_floor(sim);
    sim.add_plane({{0, 0, 1.0 * kGrainRadius}, {0, 0, -1}, 1});  // the lid: 0.5 r deep on both
    sim.add_sphere(
        {{0, 0, 0.5 * kGrainRadius + 1e-6 * kGrainRadius}, {}, {}, kGrainRadius, 2600, 0});
    const std::string m = stop_of(sim, 200);
    EXPECT_NE(m.find("overlaps wall"), std::string::npos) << m;
    EXPECT_NE(m.find(k == 0 ? "(limit 1)" : "(limit 1.5)"), std::string::npos) << m;
    steps[k] = stop_step(m);
  }
  EXPECT_GT(steps[0], 5) << steps[1];  // a growth over steps, not one jump
  EXPECT_LE(steps[1] - steps[0], 2);   // geometric: the raised guard buys a step or two
  EXPECT_GE(steps[1], steps[0]);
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
  return stop_of(sim, 2000);  // the grain would stop at an overlap of 0.18 m, 3.7 r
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
