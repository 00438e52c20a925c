// Shear history belongs to the pair of particles: it survives re-ordering and rebuilds.
#include <gtest/gtest.h>

#include <cmath>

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
std::vector<double> sheared_pair(int resort_at, Ordering ordering) {
  Simulation sim(two_sphere_config());
  sim.set_contact(0, 0, PairParams::given(1e5, 2e4, 0.5));
  const double r = 0.05;
  sim.add_sphere({{0, 0, 0}, {0, 0, 0}, {}, r, 2600, 0});
  sim.add_sphere({{0, 0, 2 * r - 1e-3}, {0.02, 0, 0}, {}, r, 2600, 0});
  std::vector<double> trace;
  for (int s = 0; s < 200; ++s) {
    if (s == resort_at) sim.rebuild_now(ordering);
    sim.step();
    const auto st = test::state_by_id(sim);
    trace.insert(trace.end(), st.begin(), st.end());
  }
  EXPECT_GT(std::abs(sim.force(1).x), 1.0) << "the contact must carry a shear force";
  return trace;
}

TEST(ShearHistory, ReorderingMidContactIsBitwiseInvisible) {
  const auto plain = sheared_pair(-1, Ordering::morton);
  const auto reversed = sheared_pair(100, Ordering::reversed);
  const auto rebuilt = sheared_pair(100, Ordering::morton);
  ASSERT_EQ(plain.size(), reversed.size());
  for (std::size_t k = 0; k < plain.size(); ++k) {
    ASSERT_EQ(plain[k], reversed[k]) << "entry " << k;
    ASSERT_EQ(plain[k], rebuilt[k]) << "entry " << k;
  }
}

TEST(ShearHistory, SurvivesRebuildsInAShearedBed) {
  // A bed sheared by a moving wall-less flow: forced reversed re-sorts every 50 steps change
  // only the order of summation, so forces agree to round-off with the untouched run.
  auto run = [](bool resort) {
    SimulationConfig c;
    c.domain = {{0, 0, 0}, {0.3, 0.3, 0.6}};
    c.time_step = 5e-5;
    c.skin = 0.004;
    Simulation sim(c);
    sim.set_contact(0, 0, PairParams::given(2e4, 2e3, 0.5, 0.1, 0.1));
    sim.add_box_walls(c.domain, true);
    for (auto s : test::lattice_spheres(300, c.domain, 0.01, 0.02, 7)) sim.add_sphere(s);
    sim.set_local_damping(0.3);
    sim.step(3000);
    for (std::size_t i = 0; i < sim.particle_count(); ++i)
      sim.set_velocity(ParticleId(i), {0.05, 0, 0});
    for (int k = 0; k < 6; ++k) {
      if (resort) sim.rebuild_now(Ordering::reversed);
      sim.step(50);
    }
    return test::state_by_id(sim);
  };
  const auto a = run(false), b = run(true);
  double worst = 0, scale = 0;
  for (std::size_t k = 0; k < a.size(); ++k) {
    worst = std::max(worst, std::abs(a[k] - b[k]));
    scale = std::max(scale, std::abs(a[k]));
  }
  EXPECT_LT(worst, 1e-9 * scale);
}

}  // namespace
}  // namespace dem
