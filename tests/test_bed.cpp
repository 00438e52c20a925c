// A settled bed: statics (the walls carry its weight) and determinism (thread count).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "cases/lib/bed.hpp"
#include "engine/simulation.hpp"
#include "support.hpp"

namespace dem {
namespace {

constexpr double kRmin = 0.01, kRmax = 0.02;

SimulationConfig bed_config(int threads) {
  SimulationConfig c;
  c.domain = {{0, 0, 0}, {0.4, 0.4, 0.8}};
  c.time_step = 5e-5;  // lightest grain: contact time ~ pi sqrt(m*/kn) = 2.1e-3 s, 40+ steps
  c.skin = 0.004;
  c.threads = threads;
  c.particle_block = 128;  // many blocks even in a small bed
  c.pair_block = 256;
  return c;
}

void fill_bed(Simulation& sim, std::size_t n, std::uint32_t seed) {
  sim.set_contact(0, 0, PairParams::given(2e4, 2e3, 0.5, 0.2, 0.2));
  sim.add_box_walls(sim.config().domain, true);
  for (const auto& s : test::lattice_spheres(n, sim.config().domain, kRmin, kRmax, seed))
    sim.add_sphere(s);
}

TEST(SettledBed, WallsCarryTheWeight) {
  Simulation sim(bed_config(2));
  fill_bed(sim, 1000, 3);
  cases::settle(sim, 3.0, 1e-9, 0.5, 200);  // strong local damping while settling, then none
  sim.step(200);                            // the reaction of an undamped bed
  double weight = 0;
  for (std::size_t i = 0; i < sim.particle_count(); ++i) weight += 9.8 * sim.particles().mass(i);
  Vec3d carried{};
  for (std::size_t w = 0; w < sim.walls().size(); ++w) carried += sim.wall_force(w);
  std::printf("walls carry %.5f of the weight (%zu spheres, coordination %.2f)\n",
              -carried.z / weight, sim.particle_count(), sim.coordination_number());
  EXPECT_NEAR(-carried.z / weight, 1.0, 0.005) << "kinetic energy " << sim.energies().kinetic_sand;
  EXPECT_NEAR(carried.x / weight, 0.0, 1e-3);
  EXPECT_GT(sim.coordination_number(), 3.0);
}

TEST(Determinism, OneAndTwoThreadsBitwiseIdentical) {
  auto run = [](int threads, KernelKind kernel) {
    Simulation sim(bed_config(threads));
    sim.set_kernel(kernel);
    fill_bed(sim, 1200, 9);
    sim.set_local_damping(0.5);
    sim.step(10000);  // fall and pile up
    sim.set_local_damping(0.05);
    sim.step(1000);
    EXPECT_GT(sim.sand_contacts(), 500u);
    return test::state_by_id(sim);
  };
  for (KernelKind k : {KernelKind::packed, KernelKind::simd, KernelKind::scalar}) {
    const auto one = run(1, k), two = run(2, k);
    ASSERT_EQ(one.size(), two.size());
    std::size_t differing = 0;
    for (std::size_t i = 0; i < one.size(); ++i) differing += one[i] != two[i];
    EXPECT_EQ(differing, 0u) << to_string(k);
  }
}

TEST(Determinism, SameRunTwiceWithOrderingOff) {
  auto run = [] {
    SimulationConfig c = bed_config(2);
    c.ordering = Ordering::none;
    Simulation sim(c);
    fill_bed(sim, 400, 2);
    sim.step(300);
    return test::state_by_id(sim);
  };
  EXPECT_EQ(run(), run());
}

}  // namespace
}  // namespace dem

namespace dem {
namespace {

TEST(InnerList, PruningChangesNothingBitwise) {
  // The inner (pruned) list holds every contact, so running with it or with the outer list
  // alone (inner_skin = skin) gives the same state, bit for bit, while far fewer pairs are
  // evaluated.
  auto run = [](double inner_skin, std::size_t* evaluated, std::uint64_t* prunes) {
    SimulationConfig c = bed_config(2);
    c.inner_skin = inner_skin;
    Simulation sim(c);
    fill_bed(sim, 1200, 5);
    sim.set_local_damping(0.5);
    sim.step(6000);
    sim.set_local_damping(0.02);
    sim.step(600);
    *evaluated = sim.pair_count();
    *prunes = sim.prunes();
    return test::state_by_id(sim);
  };
  std::size_t pruned_pairs = 0, full_pairs = 0;
  std::uint64_t prunes = 0, no_prunes = 0;
  const auto pruned = run(0.001, &pruned_pairs, &prunes);
  const auto full = run(0.004, &full_pairs, &no_prunes);
  EXPECT_EQ(pruned, full);
  EXPECT_LT(pruned_pairs, full_pairs);
  EXPECT_GT(prunes, 0u);
}

}  // namespace
}  // namespace dem

namespace dem {
namespace {

TEST(Gather, SumsEveryPairOfAParticleInPairOrder) {
  // The gather's view of the pair list (one run of entries per particle: its row, then its
  // column) sums exactly what a plain pass over the pair list gives: +F where the particle is
  // i and -F where it is j, each in pair order; the torque (r - g/2) M of every pair it is in;
  // the largest half overlap.
  Simulation sim(bed_config(2));
  fill_bed(sim, 600, 11);
  sim.set_local_damping(0.5);
  sim.step(8000);  // fallen and in contact, lists rebuilt and re-selected on the way
  const SandPairs& P = sim.pairs();
  const ParticleStore& s = sim.particles();
  const std::size_t n = s.size();
  std::vector<Vec3d> force(n), torque(n);
  std::vector<double> largest(n, 0.0);
  std::vector<int> seen(n, 0);
  for (int side = 0; side < 2; ++side)  // rows first (p is i), then columns (p is j)
    for (std::size_t k = 0; k < P.size(); ++k) {
      const std::size_t p = side == 0 ? P.i[k] : P.j[k];
      const double* o = P.out.data() + kOutStride * k;
      const double sign = side == 0 ? 1.0 : -1.0;
      for (int c = 0; c < 3; ++c) (&force[p].x)[c] += sign * o[c];
      for (int c = 0; c < 3; ++c)
        (&torque[p].x)[c] = std::fma(s.radius[p] - o[3], o[4 + c], (&torque[p].x)[c]);
      largest[p] = std::max(largest[p], o[3]);
      ++seen[p];
    }
  std::size_t with_pairs = 0;
  for (std::size_t p = 0; p < n; ++p) {
    const PairSums got = P.sum_of(p, s.radius[p]);
    EXPECT_EQ(got.force.x, force[p].x) << p;  // the same additions in the same order
    EXPECT_EQ(got.force.y, force[p].y) << p;
    EXPECT_EQ(got.force.z, force[p].z) << p;
    const double scale = 1e-12 * (1.0 + std::sqrt(norm2(torque[p])));
    EXPECT_NEAR(got.torque.x, torque[p].x, scale) << p;
    EXPECT_NEAR(got.torque.y, torque[p].y, scale) << p;
    EXPECT_NEAR(got.torque.z, torque[p].z, scale) << p;
    EXPECT_EQ(got.max_half_overlap, largest[p]) << p;
    EXPECT_EQ(P.entry_begin(p + 1) - P.entry_begin(p), std::size_t(seen[p])) << p;
    with_pairs += seen[p] > 0;
  }
  EXPECT_EQ(P.entry_count(), 2 * P.size());
  EXPECT_GT(with_pairs, n / 2);  // a bed in contact, not an empty list
}

}  // namespace
}  // namespace dem
