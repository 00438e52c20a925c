// Frictionless, undamped spheres in a closed box: kinetic + elastic energy is conserved by
// velocity Verlet; the drift shrinks with the step. With friction, dashpots and local damping:
// kinetic + gravitational + elastic + what the energy ledger counts as dissipated is conserved.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <random>
#include <vector>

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

// Grains falling into a closed box and coming to rest, under one mechanism of dissipation or all
// three. Returns the energy balance's largest error over the dissipated energy, and the share of
// the available energy (start minus the end's potential energy) that was dissipated.
struct Balance {
  double error = 0, dissipated_share = 0, local_damping_share = 0;
  std::vector<double> end_state;  // every particle's, by id
};
Balance energy_balance(double friction, double beta, double alpha, double dt, bool ledger = true,
                       LawPolicy law = kSpecLaw, double rolling_friction = 0.0) {
  SimulationConfig c;
  c.domain = {{0, 0, 0}, {0.3, 0.3, 0.6}};
  c.time_step = dt;
  c.skin = 0.004;
  Simulation sim(c);
  sim.set_contact(
      0, 0,
      PairParams::given(2e4, 2e3, friction, beta, beta).with_rolling_friction(rolling_friction));
  sim.add_box_walls(c.domain, false);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> uv(-1.0, 1.0);
  for (auto s : test::lattice_spheres(300, c.domain, 0.01, 0.02, 9)) {
    s.velocity = {uv(rng), uv(rng), uv(rng)};
    s.spin = {20 * uv(rng), 20 * uv(rng), 20 * uv(rng)};
    sim.add_sphere(s);
  }
  sim.set_local_damping(alpha);
  sim.set_law(law);
  sim.set_energy_ledger(ledger);
  const double e0 = sim.energies().total();
  double worst = 0;
  const auto stretch = std::uint64_t(std::llround(0.005 / dt));  // 0.4 s in 80 stretches
  for (int k = 0; k < 80; ++k) {
    sim.step(stretch);
    const double balance = sim.energies().total() + sim.dissipated_energy().total();
    worst = std::max(worst, std::abs(balance - e0));
  }
  const Energies end = sim.energies();
  const DissipatedEnergy d = sim.dissipated_energy();
  const double available = e0 - end.gravitational;
  return {worst / std::max(d.total(), 1e-300), d.total() / available, d.local_damping / available,
          test::state_by_id(sim)};
}

// The ledger samples each contact's power once a step (the dashpots' at the half step's
// velocity), so the balance closes to first order in dt / contact time: the runs take 2.5e-5 s,
// ~120 steps per collision of the lightest pair (pi sqrt(m*/kn) ~ 3 ms).
TEST(Energy, BalanceWithFrictionDashpotsAndLocalDamping) {
  struct Case {
    const char* name;
    double friction, beta, alpha;
    LawPolicy law = kSpecLaw;
    double rolling_friction = 0.0;
    double least_share = 0.2;  // of the available energy the mechanisms take
  };
  for (const Case m : {Case{"friction", 0.5, 0.0, 0.0}, Case{"dashpots", 0.0, 0.3, 0.0},
                       Case{"local damping", 0.0, 0.0, 0.3}, Case{"all three", 0.5, 0.3, 0.3},
                       Case{"LAMMPS's law", 0.5, 0.3, 0.3, kLammpsLaw},
                       Case{"rolling resist.", 0.5, 0.0, 0.0, kSpecLaw, 0.3},
                       // frictionless: only the spins' energy is the rolling springs' to take
                       Case{"rolling alone", 0.0, 0.0, 0.0, kSpecLaw, 0.3, 0.002}}) {
    const Balance b =
        energy_balance(m.friction, m.beta, m.alpha, 2.5e-5, true, m.law, m.rolling_friction);
    std::printf(
        "%-14s dissipated %.1f %% of the available energy (local damping %.1f %%), "
        "balance within %.3f %% of it\n",
        m.name, 100 * b.dissipated_share, 100 * b.local_damping_share, 100 * b.error);
    EXPECT_GT(b.dissipated_share, m.least_share) << m.name;  // each mechanism takes a share
    EXPECT_LT(b.error, 0.01) << m.name;
  }
  // First order: twice the step, about twice the error (the strongest dashpots).
  const double coarse = energy_balance(0.0, 0.3, 0.0, 5e-5).error,
               fine = energy_balance(0.0, 0.3, 0.0, 2.5e-5).error;
  std::printf("dashpots: balance within %.3f %% (dt 5e-5 s), %.3f %% (2.5e-5 s)\n", 100 * coarse,
              100 * fine);
  EXPECT_GT(coarse / fine, 1.5);
  EXPECT_LT(coarse / fine, 2.5);
  // Each run balances only with its own mechanism counted (a share of 20 % or more): the ledger
  // missing any one fails. And the ledger is an output only: the same run without it ends in
  // the same state bitwise.
  const std::vector<double> with = energy_balance(0.5, 0.3, 0.3, 5e-5).end_state;
  const std::vector<double> without = energy_balance(0.5, 0.3, 0.3, 5e-5, false).end_state;
  ASSERT_EQ(with.size(), without.size());
  EXPECT_EQ(std::memcmp(with.data(), without.data(), with.size() * sizeof(double)), 0);
}

}  // namespace
}  // namespace dem
