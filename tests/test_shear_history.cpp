// Shear history belongs to the pair of particles: it survives re-ordering and rebuilds.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>

#include "engine/simulation.hpp"
#include "support.hpp"

namespace dem {
namespace {

SimulationConfig two_sphere_config() {
  SimulationConfig c;
  c.domain = {{-1, -1, -1}, {1, 1, 1}};
  c.gravity = {0, 0, 0};
  c.time_step = 2e-5;
  c.skin = 0.01;
  return c;
}

// Two spheres pressed together (overlap) with a tangential relative velocity: the spring
// builds up. `resort_at` forces a rebuild that turns the pair round (reversed order).
std::vector<double> sheared_pair(int resort_at, bool reversed) {
  Simulation sim(two_sphere_config());
  sim.set_contact(0, 0, PairParams::given(1e5, 2e4, 0.5));
  const double r = 0.05;
  sim.add_sphere({{0, 0, 0}, {0, 0, 0}, {}, r, 2600, 0});
  sim.add_sphere({{0, 0, 2 * r - 1e-3}, {0.02, 0, 0}, {}, r, 2600, 0});
  std::vector<double> trace;
  for (int s = 0; s < 200; ++s) {
    if (s == resort_at) reversed ? test::rebuild_reversed(sim) : sim.rebuild_now(Ordering::morton);
    sim.step();
    const auto st = test::state_by_id(sim);
    trace.insert(trace.end(), st.begin(), st.end());
  }
  EXPECT_GT(std::abs(sim.force(1).x), 1.0) << "the contact must carry a shear force";
  return trace;
}

TEST(ShearHistory, ReorderingMidContactIsBitwiseInvisible) {
  const auto plain = sheared_pair(-1, false);
  const auto reversed = sheared_pair(100, true);
  const auto rebuilt = sheared_pair(100, false);
  ASSERT_EQ(plain.size(), reversed.size());
  for (std::size_t k = 0; k < plain.size(); ++k) {
    ASSERT_EQ(plain[k], reversed[k]) << "entry " << k;
    ASSERT_EQ(plain[k], rebuilt[k]) << "entry " << k;
  }
}

// A settled bed put into simple shear (vx = rate x (z - mid-height) for every grain, a velocity
// gradient, not a translation): the contacts slide past each other, their springs load, and the
// grains drift past the skin (the lists are rebuilt, fully and partly).
struct ShearedBed {
  std::unique_ptr<Simulation> sim;
  static ShearedBed settled() {
    SimulationConfig c;
    c.domain = {{0, 0, 0}, {0.3, 0.3, 0.6}};
    c.time_step = 5e-5;
    c.skin = 0.004;
    auto sim = std::make_unique<Simulation>(c);
    sim->set_contact(0, 0, PairParams::given(2e4, 2e3, 0.5, 0.1, 0.1));
    sim->add_box_walls(c.domain, true);
    for (auto s : test::lattice_spheres(300, c.domain, 0.01, 0.02, 7)) sim->add_sphere(s);
    sim->set_local_damping(0.3);
    sim->step(3000);
    double top = 0;
    for (std::size_t i = 0; i < sim->particle_count(); ++i)
      top = std::max(top, sim->position(ParticleId(i)).z);
    for (std::size_t i = 0; i < sim->particle_count(); ++i) {
      const auto p = ParticleId(i);
      sim->set_velocity(p, {20.0 * (sim->position(p).z - 0.5 * top), 0, 0});  // rate 20 1/s
    }
    return {std::move(sim)};
  }
};

// The largest shear spring of the sand pairs, N.
double largest_spring(const Simulation& sim) {
  const SandPairs& p = sim.pairs();
  double spring = 0;
  p.for_each_pair([&](std::size_t k) {
    spring = std::max(spring, std::sqrt(p.shear_x[k] * p.shear_x[k] + p.shear_y[k] * p.shear_y[k] +
                                        p.shear_z[k] * p.shear_z[k]));
  });
  return spring;
}

// How far two states are apart, over the largest magnitude.
double relative_difference(const std::vector<double>& a, const std::vector<double>& b) {
  double worst = 0, scale = 0;
  for (std::size_t k = 0; k < a.size(); ++k)
    worst = std::max(worst, std::abs(a[k] - b[k])), scale = std::max(scale, std::abs(a[k]));
  return worst / scale;
}

TEST(ShearHistory, SurvivesRebuildsInAShearedBed) {
  // Six stretches of 50 steps; between them nothing (the reference), a re-sort with the
  // particles' order reversed (every pair then lists its particles the other way round), or
  // (the negative control) a restore of the state without its contact histories.
  enum class Between { nothing, reversed_resort, histories_dropped };
  auto run = [](Between between, double* springs = nullptr, std::uint64_t* rebuilds = nullptr) {
    ShearedBed bed = ShearedBed::settled();
    const std::uint64_t before = bed.sim->rebuilds() + bed.sim->partial_rebuilds();
    for (int k = 0; k < 6; ++k) {
      if (between == Between::reversed_resort) test::rebuild_reversed(*bed.sim);
      if (between == Between::histories_dropped) {
        SimulationState st = bed.sim->capture_state();
        st.pair_history.clear();
        bed.sim = std::make_unique<Simulation>(st);
      }
      bed.sim->step(50);
    }
    if (springs) *springs = largest_spring(*bed.sim);
    if (rebuilds) *rebuilds = bed.sim->rebuilds() + bed.sim->partial_rebuilds() - before;
    return test::state_by_id(*bed.sim);
  };
  double springs = 0;
  std::uint64_t rebuilds = 0;
  const auto reference = run(Between::nothing, &springs, &rebuilds);
  EXPECT_GT(springs, 1e-2) << "the shear must load the springs (N)";
  EXPECT_GT(rebuilds, 0u) << "the grains must drift past the skin";
  const double resorted = relative_difference(reference, run(Between::reversed_resort));
  const double dropped = relative_difference(reference, run(Between::histories_dropped));
  std::printf(
      "sheared bed: largest spring %.3g N, %llu rebuilds; reversed re-sorts %.2g, "
      "histories dropped %.2g (relative)\n",
      springs, static_cast<unsigned long long>(rebuilds), resorted, dropped);
  EXPECT_LT(resorted, 1e-9);                            // the order of summation only
  EXPECT_GT(dropped, 1e3 * std::max(resorted, 1e-12));  // the test sees a lost history
}

}  // namespace
}  // namespace dem

namespace dem {
namespace {

// Two kinematic rocks, each dragging a grain along (pressed, tangential velocity): the grains'
// shear springs build up. Removing the first rock keeps the second one's springs: the second
// grain's trajectory is bitwise that of a run where the first rock stays. Before: histories were
// keyed by body index, and removing a body reset the sand springs of every body.
std::vector<double> second_grain_trace(bool remove_first) {
  SimulationConfig c = two_sphere_config();
  Simulation sim(c);
  sim.set_contact(0, 0, PairParams::given(1e5, 2e4, 0.5));
  const double r = 0.05, R = 0.2;
  sim.add_sphere({{-0.5, 0, 0}, {}, {}, r, 2600, 0});
  const ParticleId second = sim.add_sphere({{0.5, 0, 0}, {}, {}, r, 2600, 0});
  const BodyId first_rock =
      sim.add_large_sphere({{-0.5, 0, r + R - 1e-3}, {0.02, 0, 0}, {}, R, 50.0, 0, true});
  sim.add_large_sphere({{0.5, 0, r + R - 1e-3}, {0.02, 0, 0}, {}, R, 50.0, 0, true});
  std::vector<double> trace;
  for (int s = 0; s < 200; ++s) {
    if (s == 100 && remove_first) sim.remove_large_body(first_rock);
    sim.step();
    const Vec3d f = sim.force(second), v = sim.velocity(second), x = sim.position(second);
    trace.insert(trace.end(), {f.x, f.y, f.z, v.x, v.y, v.z, x.x, x.y, x.z});
  }
  EXPECT_GT(std::abs(sim.force(second).x), 1.0) << "the contact must carry a shear force";
  return trace;
}

// After a removal the bodies' ids are not their indices: a checkpoint keys the springs by id,
// and the restored run continues bitwise.
TEST(ShearHistory, SpringsOfABodyWhoseIdIsNotItsIndexSurviveACheckpoint) {
  Simulation sim(two_sphere_config());
  sim.set_contact(0, 0, PairParams::given(1e5, 2e4, 0.5));
  const double r = 0.05, R = 0.2;
  sim.add_sphere({{-0.5, 0, 0}, {}, {}, r, 2600, 0});
  sim.add_sphere({{0.5, 0, 0}, {}, {}, r, 2600, 0});
  const BodyId first =
      sim.add_large_sphere({{-0.5, 0, r + R - 1e-3}, {0.02, 0, 0}, {}, R, 50.0, 0, true});
  const BodyId second =
      sim.add_large_sphere({{0.5, 0, r + R - 1e-3}, {0.02, 0, 0}, {}, R, 50.0, 0, true});
  sim.step(50);
  sim.remove_large_body(first);
  sim.step(50);
  const SimulationState st = sim.capture_state();
  ASSERT_EQ(st.body_history.size(), 1u);
  EXPECT_EQ(st.body_history[0].body, second);
  Simulation restored(st);
  sim.step(50);
  restored.step(50);
  EXPECT_EQ(test::state_by_id(sim), test::state_by_id(restored));
  EXPECT_GT(std::abs(restored.force(1).x), 1.0);
}

TEST(ShearHistory, RemovingOneBodyKeepsTheSpringsOfTheOthers) {
  const auto kept = second_grain_trace(false);
  const auto removed = second_grain_trace(true);
  ASSERT_EQ(kept.size(), removed.size());
  for (std::size_t k = 0; k < kept.size(); ++k) ASSERT_EQ(kept[k], removed[k]) << "entry " << k;
}

}  // namespace
}  // namespace dem
