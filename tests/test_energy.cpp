// Frictionless, undamped spheres in a closed box: kinetic + elastic energy is conserved by
// velocity Verlet; the drift shrinks with the step.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

#include "engine/simulation.hpp"
#include "support.hpp"

namespace dem {
namespace {

double max_energy_drift(double dt, std::uint64_t steps) {
  SimulationConfig c;
  c.domain = {{0, 0, 0}, {0.4, 0.4, 0.4}};
  c.gravity = {0, 0, 0};
  c.time_step = dt;
  c.skin = 0.004;
  Simulation sim(c);
  sim.set_contact(0, 0, PairParams::given(1e4, 1e3, 0.0));  // frictionless, no dashpot
  sim.add_box_walls(c.domain, false);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> uv(-1.0, 1.0);
  for (auto s : test::lattice_spheres(200, c.domain, 0.012, 0.02, 5)) {
    s.velocity = {uv(rng), uv(rng), uv(rng)};
    sim.add_sphere(s);
  }
  const double e0 = sim.energies().total();
  double worst = 0;
  for (std::uint64_t s = 0; s < steps; s += 100) {
    sim.step(100);
    worst = std::max(worst, std::abs(sim.energies().total() - e0) / e0);
  }
  return worst;
}

TEST(Energy, FrictionlessUndampedBoxConservesEnergy) {
  // contact time of the lightest pair ~ pi sqrt(m*/kn) ~ 4.6e-3 s: dt = 5e-5 is ~90 steps
  const double coarse = max_energy_drift(5e-5, 10000);
  const double fine = max_energy_drift(2.5e-5, 20000);
  std::printf(
      "energy drift over 10,000 steps: %.3e (dt 5e-5 s), %.3e (dt 2.5e-5 s, 20,000 steps)\n",
      coarse, fine);
  EXPECT_LT(coarse, 1e-3);
  EXPECT_LT(fine, coarse);
}

}  // namespace
}  // namespace dem
