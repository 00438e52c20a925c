// The broad phase against brute force: every overlapping pair, sand-sand and sand-large body,
// in random polydisperse boxes (radius ratio 2) with one sphere 20x the largest grain.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "engine/cell_grid.hpp"
#include "engine/errors.hpp"
#include "engine/simulation.hpp"

namespace dem {
namespace {

OverlapSet brute_force(const Simulation& sim) {
  OverlapSet o;
  const ParticleStore& s = sim.particles();
  for (std::size_t a = 0; a < s.size(); ++a) {
    for (std::size_t b = a + 1; b < s.size(); ++b) {
      const double reach = s.radius[a] + s.radius[b];
      if (norm2(s.position(b) - s.position(a)) < reach * reach)
        o.sand_sand.emplace_back(std::min(s.id[a], s.id[b]), std::max(s.id[a], s.id[b]));
    }
    for (const auto& body : sim.bodies()) {
      const double reach = s.radius[a] + body.radius;
      if (norm2(body.position - s.position(a)) < reach * reach)
        o.sand_body.emplace_back(s.id[a], body.id);
    }
  }
  std::sort(o.sand_sand.begin(), o.sand_sand.end());
  std::sort(o.sand_body.begin(), o.sand_body.end());
  return o;
}

class BroadPhase : public ::testing::TestWithParam<std::uint32_t> {};

TEST_P(BroadPhase, EqualsBruteForceWhileParticlesMove) {
  std::mt19937_64 rng(GetParam());
  const double rmin = 0.01, rmax = 0.02;
  SimulationConfig c;
  c.stop_outside_domain = false;  // grains beyond the box are part of the test
  c.max_overlap_fraction = 1e9;   // so are deep overlaps
  c.domain = {{0, 0, 0}, {0.6, 0.5, 0.4}};
  c.gravity = {0, 0, -9.8};
  c.time_step = 1e-4;
  c.skin = 0.005;
  c.body_skin = 0.02;
  c.particle_block = 64;
  Simulation sim(c);
  sim.set_contact(0, 0, PairParams::given(500.0, 50.0, 0.5));  // soft: overlaps are allowed here
  std::uniform_real_distribution<double> ux(0, 0.6), uy(0, 0.5), uz(0, 0.4), ur(rmin, rmax),
      uv(-0.5, 0.5);
  for (int k = 0; k < 1500; ++k)
    sim.add_sphere(
        {{ux(rng), uy(rng), uz(rng)}, {uv(rng), uv(rng), uv(rng)}, {}, ur(rng), 2600, 0});
  // a few outside the box too: the grid clamps them
  sim.add_sphere({{0.65, 0.25, 0.2}, {}, {}, rmax, 2600, 0});
  sim.add_sphere({{0.64, 0.25, 0.2}, {}, {}, rmax, 2600, 0});
  sim.add_large_sphere({{0.3, 0.25, 0.35}, {0.0, 0.0, -1.5}, {}, 20 * rmax, 50.0, 0, true});
  for (int round = 0; round < 6; ++round) {
    sim.step(round == 0 ? 1 : 40);
    const OverlapSet got = sim.overlaps(), want = brute_force(sim);
    EXPECT_EQ(got.sand_sand, want.sand_sand) << "seed " << GetParam() << " round " << round;
    EXPECT_EQ(got.sand_body, want.sand_body) << "seed " << GetParam() << " round " << round;
    EXPECT_GT(want.sand_sand.size(), 100u);
    EXPECT_GT(want.sand_body.size(), 5u);
  }
  EXPECT_GT(sim.rebuilds(), 1u);
  EXPECT_GT(sim.body_list_rebuilds() + sim.rebuilds(), 2u);
}

INSTANTIATE_TEST_SUITE_P(Seeds, BroadPhase, ::testing::Values(1u, 2u, 3u, 4u));

// A partial rebuild re-bins only the grains that moved: the grid must be the one a full bin
// at the new positions makes (the same cells, each one's members in index order), through
// rounds of grains moving across cells, some back and forth, some not leaving theirs.
TEST(BroadPhase, RebinOfTheMovedGrainsIsTheFullBin) {
  std::mt19937_64 rng(31);
  const std::size_t n = 4000;
  std::uniform_real_distribution<double> u(0.0, 1.0), jump(-0.15, 0.15);
  std::vector<double> x(n), y(n), z(n);
  for (std::size_t p = 0; p < n; ++p) x[p] = u(rng), y[p] = u(rng), z[p] = 0.5 * u(rng);
  CellGrid grid, full;
  const Box box{{0, 0, 0}, {1, 1, 0.5}};
  grid.configure(box, 0.05, 1e6), full.configure(box, 0.05, 1e6);
  grid.bin(x.data(), y.data(), z.data(), n);
  std::uniform_int_distribution<std::size_t> pick(0, n - 1);
  std::size_t changed_cells = 0;
  for (int round = 0; round < 12; ++round) {
    std::vector<std::uint8_t> flag(n, 0);
    for (int c = 0; c < 150; ++c) flag[pick(rng)] = 1;
    std::vector<std::uint32_t> moved;
    for (std::size_t p = 0; p < n; ++p) {
      if (flag[p] == 0) continue;
      moved.push_back(std::uint32_t(p));
      const auto before = grid.rank_of(x[p], y[p], z[p]);
      x[p] = std::clamp(x[p] + jump(rng), 0.0, 0.999),
      y[p] = std::clamp(y[p] + jump(rng), 0.0, 0.999);
      changed_cells += grid.rank_of(x[p], y[p], z[p]) != before;
    }
    grid.rebin(x.data(), y.data(), z.data(), n, moved.data(), moved.size());
    full.bin(x.data(), y.data(), z.data(), n);
    ASSERT_EQ(grid.order(), full.order()) << "round " << round;
    for (std::uint32_t r = 0; r < full.cells(); ++r) {
      ASSERT_EQ(grid.begin(r), full.begin(r)) << "round " << round << " cell " << r;
    }
    ASSERT_FALSE(grid.is_sorted());
  }
  EXPECT_GT(changed_cells, 12u * 100u);  // most moves cross cells
}

TEST(BroadPhase, DomainFarTooLargeForTheSandIsRefused) {
  // 100 grains of 1 cm in a 60 m box would need ~2.7e10 cells of 2.4 cm: refused when the run
  // starts, with the numbers, before any table is allocated (and at once, not after a sort of
  // the cells); the same grains in a 1 m box run.
  auto run = [](double side) {
    SimulationConfig c;
    c.domain = {{0, 0, 0}, {side, side, side}};
    c.skin = 0.004;
    Simulation sim(c);
    sim.set_contact(0, 0, PairParams::given(2e4, 2e3, 0.5, 0.1, 0.1));
    for (int row = 0; row < 10; ++row)
      for (int col = 0; col < 10; ++col)
        sim.add_sphere({{0.05 + 0.03 * col, 0.05 + 0.03 * row, 0.05}, {}, {}, 0.01, 2600});
    sim.step(1);
  };
  EXPECT_NO_THROW(run(1.0));
  try {
    run(60.0);
    FAIL() << "a 60 m box for 100 one-centimetre grains was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("far too large for the sand size"), std::string::npos)
        << e.what();
  }
}

TEST(BroadPhase, PartialRebuildsMissNoOverlap) {
  // Grains at rest (placed apart), one in fifty thrown at up to 1 m/s and a body ploughing through:
  // the rebuilds search only the grains that moved, and the lists still hold every overlap.
  std::mt19937_64 rng(7);
  SimulationConfig c;
  c.stop_outside_domain = false;
  c.max_overlap_fraction = 1e9;
  c.domain = {{0, 0, 0}, {0.6, 0.5, 0.4}};
  c.gravity = {0, 0, 0};
  c.time_step = 1e-4;
  c.skin = 0.005;
  c.body_skin = 0.02;
  c.particle_block = 64;
  Simulation sim(c);
  sim.set_contact(0, 0, PairParams::given(500.0, 50.0, 0.5));
  std::uniform_real_distribution<double> ux(0, 0.6), uy(0, 0.5), uz(0, 0.4), ur(0.01, 0.02),
      uv(-1.0, 1.0), u01(0.0, 1.0);
  std::vector<std::pair<Vec3d, double>> placed;
  while (placed.size() < 1500) {  // random positions, no overlaps
    const Vec3d x{ux(rng), uy(rng), uz(rng)};
    const double r = ur(rng);
    bool clear = norm2(x - Vec3d{0.3, 0.25, 0.35}) > (0.06 + r) * (0.06 + r);  // the body's room
    for (const auto& [y, q] : placed) clear = clear && norm2(x - y) > (r + q) * (r + q);
    if (!clear) continue;
    placed.emplace_back(x, r);
    const bool thrown = u01(rng) < 0.02;
    const Vec3d v = thrown ? Vec3d{uv(rng), uv(rng), uv(rng)} : Vec3d{};
    sim.add_sphere({x, v, {}, r, 2600, 0});
  }
  sim.add_large_sphere({{0.3, 0.25, 0.35}, {0.0, 0.0, -1.5}, {}, 0.06, 50.0, 0, true});
  std::size_t most_sand = 0, most_body = 0;
  for (int round = 0; round < 8; ++round) {
    sim.step(round == 0 ? 1 : 40);
    const OverlapSet got = sim.overlaps(), want = brute_force(sim);
    EXPECT_EQ(got.sand_sand, want.sand_sand) << "round " << round;
    EXPECT_EQ(got.sand_body, want.sand_body) << "round " << round;
    most_sand = std::max(most_sand, want.sand_sand.size());
    most_body = std::max(most_body, want.sand_body.size());
  }
  EXPECT_GT(most_sand, 10u);
  EXPECT_GT(most_body, 3u);
  std::printf("%llu full and %llu partial rebuilds\n", (unsigned long long)sim.rebuilds(),
              (unsigned long long)sim.partial_rebuilds());
  EXPECT_GT(sim.partial_rebuilds(), 2 * sim.rebuilds());
}

TEST(BroadPhase, LargeBodyDoesNotInflateTheCells) {
  SimulationConfig c;
  c.stop_outside_domain = false;  // grains beyond the box are part of the test
  c.max_overlap_fraction = 1e9;   // so are deep overlaps
  c.domain = {{0, 0, 0}, {1, 1, 1}};
  c.time_step = 1e-4;
  Simulation sim(c);
  sim.set_contact(0, 0, PairParams::given(500.0, 50.0, 0.5));
  sim.add_sphere({{0.5, 0.5, 0.5}, {}, {}, 0.02, 2600, 0});
  sim.add_large_sphere({{0.5, 0.5, 0.5}, {}, {}, 0.4, 50.0, 0});
  sim.step();
  EXPECT_EQ(sim.pair_count(), 0u);  // the body is not in the sand pair list at all
  EXPECT_LT(sim.cell_size(), 2 * 0.02 + c.skin + 0.02);  // sized from the sand, not the body
  EXPECT_EQ(sim.overlaps().sand_body.size(), 1u);
}

}  // namespace
}  // namespace dem

namespace dem {
namespace {

TEST(BroadPhase, BodyHundredTimesAGrainFindsEveryTouchingGrain) {
  // The upper size ratio: a sphere 100x the largest grain resting in a layer of grains.
  const double r = 0.01, R = 100 * r;
  SimulationConfig c;
  c.stop_outside_domain = false;  // grains beyond the box are part of the test
  c.max_overlap_fraction = 1e9;   // so are deep overlaps
  c.domain = {{-1.5, -1.5, 0}, {1.5, 1.5, 0.2}};
  c.time_step = 1e-4;
  c.skin = 0.003;
  c.body_skin = 0.02;
  Simulation sim(c);
  sim.set_contact(0, 0, PairParams::given(500.0, 50.0, 0.5));
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<double> u(-1.2, 1.2), uz(0.0, 0.2);
  for (int k = 0; k < 3000; ++k) sim.add_sphere({{u(rng), u(rng), uz(rng)}, {}, {}, r, 2600, 0});
  sim.add_large_sphere({{0, 0, R + 0.1}, {0, 0, -0.5}, {}, R, 1000.0, 0, true});
  for (int round = 0; round < 3; ++round) {
    sim.step(20);
    const OverlapSet got = sim.overlaps(), want = brute_force(sim);
    EXPECT_EQ(got.sand_body, want.sand_body) << "round " << round;
    EXPECT_GT(want.sand_body.size(), 10u);
  }
  EXPECT_LT(sim.cell_size(), 0.05);  // the grid still follows the grains
}

}  // namespace
}  // namespace dem
