// Rigid clumps of pebbles (Simulation::add_clump, PFC's clump): mass properties from the
// pebbles, torque-free rotation (angular momentum and energy kept), a one-pebble clump as the
// sphere it is, a block at rest carried by the floor, and a clump in a bed restored bitwise.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "engine/checkpoint.hpp"
#include "engine/simulation.hpp"
#include "support.hpp"

namespace dem {
namespace {

SimulationConfig open_space() {
  SimulationConfig c;
  c.domain = {{-2, -2, -2}, {2, 2, 2}};
  c.time_step = 1e-5;
  c.gravity = {0, 0, 0};
  return c;
}

TEST(Clump, MassPropertiesAreThePebbles) {
  // A dumbbell of two equal pebbles at +-d along a tilted axis: I_axis = 2 (2/5 m r^2), across
  // it 2 (2/5 m r^2 + m d^2) (m the pebble's mass, half the clump's).
  Simulation sim(open_space());
  const double r = 0.1, d = 0.3, M = 10.0, m = M / 2;
  const Vec3d axis = (1.0 / std::sqrt(3.0)) * Vec3d{1, 1, 1}, centre{0.2, -0.1, 0.5};
  const BodyId id = sim.add_clump({{centre + d * axis, centre - d * axis}, {r, r}, {}, {}, M});
  const LargeBody& b = sim.body(id);
  EXPECT_NEAR(norm2(b.position - centre), 0.0, 1e-28);
  const double along = 2 * 0.4 * m * r * r, across = 2 * (0.4 * m * r * r + m * d * d);
  EXPECT_NEAR(b.principal_inertia.x, along, 1e-12);  // (ascending)
  EXPECT_NEAR(b.principal_inertia.y, across, 1e-12);
  EXPECT_NEAR(b.principal_inertia.z, across, 1e-12);
  EXPECT_NEAR(b.radius, d + r, 1e-12) << "bounding radius";
  // the pebbles where they were given
  const BodySphere s0 = b.sphere(0), s1 = b.sphere(1);
  const double e0 =
      std::min(norm2(s0.position - (centre + d * axis)), norm2(s0.position - (centre - d * axis)));
  EXPECT_LT(e0, 1e-28);
  EXPECT_NEAR(norm2(s0.position - s1.position), 4 * d * d, 1e-12);
  EXPECT_THROW(sim.add_clump({{centre}, {}, {}, {}, M}), Error);
  EXPECT_THROW(sim.add_clump({{centre}, {0.1}, {}, {}, 0.0}), Error);
}

TEST(Clump, TorqueFreeRotationKeepsAngularMomentumAndEnergy) {
  // Three unequal pebbles (three distinct principal moments), spun about a general axis in
  // empty space: L stays, so does 1/2 w . L; the body axes precess (w changes).
  Simulation sim(open_space());
  sim.add_plane({{0, 0, -1.9}, {0, 0, 1}, 0});  // far away: the simulation needs a grid
  sim.add_sphere({{1.5, 1.5, -1.8}, {}, {}, 0.01, 2600, 0});
  const BodyId id = sim.add_clump({{{0.3, 0, 0}, {-0.2, 0.15, 0}, {0, -0.1, 0.25}},
                                   {0.1, 0.08, 0.06},
                                   {},
                                   {3.0, -1.0, 2.0},
                                   5.0});
  const double radii[3] = {0.1, 0.08, 0.06};
  double volume = 0;
  for (const double r : radii) volume += r * r * r;
  // L and 1/2 w . L summed over the pebbles where they are (solid spheres of the clump's mass
  // shared by volume): sum m r x (w x r) + 2/5 m a^2 w, independent of the body's inertia
  auto state = [&] {
    const LargeBody& b = sim.body(id);
    Vec3d L{};
    for (std::size_t k = 0; k < 3; ++k) {
      const double m = 5.0 * radii[k] * radii[k] * radii[k] / volume;
      const Vec3d arm = b.sphere(k).position - b.position;
      L += m * cross(arm, cross(b.spin, arm)) + (0.4 * m * radii[k] * radii[k]) * b.spin;
    }
    EXPECT_NEAR(sim.energies().kinetic_bodies, 0.5 * dot(b.spin, L), 1e-12)
        << "the diagnostics' kinetic energy";
    return std::pair{L, 0.5 * dot(b.spin, L)};
  };
  const auto [L0, E0] = state();
  const Vec3d w0 = sim.body(id).spin;
  sim.step(100000);  // 1 s
  const auto [L1, E1] = state();
  const double dw = std::sqrt(norm2(sim.body(id).spin - w0));
  std::printf("|L| %.6f -> %.6f, E %.6f -> %.6f J, spin changed by %.3f rad/s\n",
              std::sqrt(norm2(L0)), std::sqrt(norm2(L1)), E0, E1, dw);
  EXPECT_LT(std::sqrt(norm2(L1 - L0)), 1e-9 * std::sqrt(norm2(L0)));  // (round-off, 1e5 steps)
  EXPECT_GT(std::sqrt(norm2(L0)), 0.1);
  EXPECT_NEAR(E1 / E0, 1.0, 1e-6);
  EXPECT_GT(dw, 0.1) << "an asymmetric body's spin precesses";
}

TEST(Clump, OnePebbleClumpIsTheLargeSphere) {
  // The same sphere as a large sphere and as a one-pebble clump, dropped spinning onto a
  // frictional floor: the same bounce to round-off.
  SimulationConfig c = open_space();
  c.gravity = {0, 0, -kGravity};
  c.time_step = 2e-5;
  auto drop = [&](bool clump) {
    Simulation sim(c);
    sim.set_contact(0, 0, PairParams::given(1e6, 2e5, 0.5, 0.1, 0.1));
    sim.add_plane({{0, 0, 0}, {0, 0, 1}, 0});
    sim.add_sphere({{1.5, 1.5, 0.05}, {}, {}, 0.01, 2600, 0});
    const Vec3d p{0, 0, 0.3}, v{0.5, 0, -1}, w{0, 2, 5};
    const BodyId id =
        clump ? sim.add_clump({{p}, {0.1}, v, w, 8.0}) : sim.add_large_sphere({p, v, w, 0.1, 8.0});
    sim.step(30000);
    const LargeBody& b = sim.body(id);
    return std::array<double, 9>{b.position.x, b.position.y, b.position.z,
                                 b.velocity.x, b.velocity.y, b.velocity.z,
                                 b.spin.x,     b.spin.y,     b.spin.z};
  };
  const auto a = drop(false), b = drop(true);
  for (int k = 0; k < 9; ++k) EXPECT_NEAR(a[k], b[k], 1e-9) << k;
  EXPECT_GT(std::abs(a[1 + 0]) + std::abs(a[3] - 0.5), 1e-3) << "the floor acted on it";
}

TEST(Clump, ABlockComesToRestOnTheFloorWhichCarriesItsWeight) {
  // A 2 x 2 x 2 block of pebbles dropped tilted onto a floor, damped: it settles on one face;
  // the floor carries m g.
  SimulationConfig c = open_space();
  c.gravity = {0, 0, -kGravity};
  c.time_step = 2e-5;
  Simulation sim(c);
  sim.set_contact(0, 0, PairParams::given(1e6, 2e5, 0.5, 0.3, 0.3));
  const std::size_t floor = sim.add_plane({{0, 0, 0}, {0, 0, 1}, 0});
  sim.add_sphere({{1.5, 1.5, 0.05}, {}, {}, 0.01, 2600, 0});
  std::vector<Vec3d> centres;
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 2; ++j)
      for (int k = 0; k < 2; ++k) centres.push_back({0.1 * i, 0.1 * j + 0.03 * k, 0.3 + 0.1 * k});
  const double M = 12.0;
  const BodyId id = sim.add_clump(
      {centres, std::vector<double>(8, 0.05), {0, 0, -0.5}, {1, 0, 0}, M, 0, false, 0.3});
  sim.step(100000);  // 2 s
  const LargeBody& b = sim.body(id);
  const double weight = M * kGravity, carried = -sim.wall_force(floor).z;  // (the sand's on it)
  std::printf(
      "at rest: speed %.2e m/s, spin %.2e rad/s, lowest point %.5f m, floor %.2f N of "
      "%.2f N\n",
      std::sqrt(norm2(b.velocity)), std::sqrt(norm2(b.spin)), b.lowest_point(), carried, weight);
  EXPECT_LT(std::sqrt(norm2(b.velocity)), 1e-3);
  EXPECT_LT(std::sqrt(norm2(b.spin)), 1e-2);
  EXPECT_NEAR(carried / weight, 1.0, 0.005);
  EXPECT_GT(b.lowest_point(), -0.002);
  EXPECT_LT(b.lowest_point(), 0.0) << "resting on the floor, in contact";
}

TEST(Clump, StrikingGrainsKeepsTheTotalAngularMomentum) {
  // A spinning clump thrown off-centre through a cluster of free grains in zero gravity: the
  // pebbles' forces act on the clump about its centre of mass; grains and clump together keep
  // their angular momentum about the origin (orbital + spin), while each changes.
  Simulation sim(open_space());
  sim.set_contact(0, 0, PairParams::given(2e5, 4e4, 0.5));  // friction, no dashpots
  const double rho = 2600, r = 0.02;
  std::vector<ParticleId> grains;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      grains.push_back(
          sim.add_sphere({{0.3 + 0.05 * i, 0.05 * j - 0.05, 0.02 * i}, {}, {}, r, rho, 0}));
  const double M = 4.0;
  const BodyId id = sim.add_clump({{{-0.2, 0.02, 0.0}, {-0.3, 0.05, 0.03}, {-0.25, -0.03, 0.05}},
                                   {0.05, 0.04, 0.03},
                                   {3.0, 0, 0},
                                   {0, 5, 20},
                                   M});
  auto total = [&] {
    Vec3d L{};
    const double m = rho * 4.0 / 3.0 * M_PI * r * r * r;
    for (const ParticleId g : grains)
      L +=
          m * cross(sim.position(g), sim.velocity(g)) + (0.4 * m * r * r) * sim.angular_velocity(g);
    const LargeBody& b = sim.body(id);
    return L + M * cross(b.position, b.velocity) +
           angular_momentum(b.orientation, b.principal_inertia, b.spin);
  };
  const Vec3d before = total(), spin_before = sim.body(id).spin;
  sim.step(40000);  // 0.4 s: through the cluster and beyond
  const Vec3d after = total();
  double grain_speed = 0;
  for (const ParticleId g : grains)
    grain_speed = std::max(grain_speed, std::sqrt(norm2(sim.velocity(g))));
  const double change = std::sqrt(norm2(after - before)) / std::sqrt(norm2(before));
  std::printf(
      "|L| %.6f -> %.6f (relative change %.2e); the clump's spin changed by %.3f rad/s, "
      "grains up to %.2f m/s\n",
      std::sqrt(norm2(before)), std::sqrt(norm2(after)), change,
      std::sqrt(norm2(sim.body(id).spin - spin_before)), grain_speed);
  EXPECT_GT(grain_speed, 0.5) << "the clump struck the grains";
  EXPECT_GT(std::sqrt(norm2(sim.body(id).spin - spin_before)), 0.1);
  EXPECT_LT(change, 1e-6);
}

TEST(Clump, AClumpInABedIsRestoredBitwise) {
  auto sim = std::make_unique<Simulation>(test::pile_config(1));
  sim->set_contact(0, 0, PairParams::given(2e4, 2e3, 0.5, 0.2, 0.2));
  sim->set_contact(0, 1, PairParams::given(5e4, 5e3, 0.5, 0.2, 0.2));
  sim->set_contact(1, 1, PairParams::given(2e4, 2e3, 0.5));
  test::pour_pile(*sim);
  const BodyId id = sim->add_clump({{{0.13, 0.15, 0.43}, {0.17, 0.15, 0.45}, {0.15, 0.12, 0.48}},
                                    {0.03, 0.025, 0.02},
                                    {0.1, 0, -1.5},
                                    {0, 3, 0},
                                    1.0,
                                    1});
  int most = 0;
  for (int k = 0; k < 30 && most < 6; ++k) {
    sim->step(100);
    most = std::max(most, sim->body(id).sand_contacts);
  }
  std::printf("the clump at z = %.3f m, %d grains touching it\n", sim->body(id).position.z,
              sim->body(id).sand_contacts);
  ASSERT_GE(sim->body(id).sand_contacts, 2) << "the clump is in the bed";
  const SimulationState st = sim->capture_state();
  std::size_t pebbles_touched[3] = {0, 0, 0};
  for (const BodyShear& h : st.body_history) ++pebbles_touched[h.pebble];
  std::printf("springs per pebble: %zu %zu %zu\n", pebbles_touched[0], pebbles_touched[1],
              pebbles_touched[2]);
  EXPECT_GE(pebbles_touched[0] + pebbles_touched[1] + pebbles_touched[2], 2u);
  sim->rebuild_now(Ordering::morton);  // what the restore does first
  const Checkpoint cp = decode_checkpoint(encode_checkpoint(st, "{}"), "memory");
  Simulation restored(cp.state, 2);
  sim->step(1000);
  restored.step(1000);
  EXPECT_EQ(test::state_by_id(restored), test::state_by_id(*sim));
  const LargeBody &a = sim->body(id), &b = restored.body(id);
  EXPECT_EQ(a.position.z, b.position.z);
  EXPECT_EQ(a.orientation, b.orientation);
  EXPECT_EQ(a.spin.y, b.spin.y);
  EXPECT_NE(a.orientation, Quaternion{}) << "it turned";
}

}  // namespace
}  // namespace dem
