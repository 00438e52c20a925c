// Rigid discs (loading plates): only the face touches, only where a centre projects onto it,
// and a moving disc drives what it touches with its own velocity.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>

#include "engine/simulation.hpp"

namespace dem {
namespace {

std::unique_ptr<Simulation> one_ball(double x, double vz_plate) {
  SimulationConfig c;
  c.domain = {{-0.5, -0.5, -0.5}, {0.5, 0.5, 0.5}};
  c.time_step = 1e-5;
  c.skin = 0.005;
  auto sim = std::make_unique<Simulation>(c);
  sim->set_contact(0, 0, PairParams::given(1e4, 1e3, 0.5, 0.3, 0.3));
  Plane disc;
  disc.point = {0, 0, 0};
  disc.normal = {0, 0, 1};
  disc.radius = 0.1;
  disc.velocity = {0, 0, vz_plate};
  sim->add_plane(disc);
  sim->add_sphere({{x, 0, 0.0201}, {}, {}, 0.02, 2600});
  return sim;
}

TEST(Plate, CarriesABallOnItsFace) {
  const auto ball = one_ball(0.05, 0.0);
  Simulation& sim = *ball;
  sim.step(20000);  // 0.2 s: settled under the dashpot
  const double weight = 9.8 * 2600 * 4.0 / 3.0 * M_PI * 0.02 * 0.02 * 0.02;
  EXPECT_NEAR(-sim.wall_force(0).z / weight, 1.0, 1e-3);
  EXPECT_GT(sim.position(0).z, 0.019);
}

TEST(Plate, BallBesideTheDiscFallsPast) {
  const auto ball = one_ball(0.15, 0.0);
  Simulation& sim = *ball;  // centre 0.05 m beyond the rim
  sim.step(20000);
  EXPECT_LT(sim.position(0).z, -0.1);
  EXPECT_EQ(sim.wall_force(0).z, 0.0);
}

TEST(Plate, RimPushesABallSideways) {
  // A ball beside the disc at the disc's height: the rim, not the face, touches it.
  const auto ball = one_ball(0.115, 0.0);  // centre 0.015 m beyond the rim, radius 0.02
  Simulation& sim = *ball;
  sim.set_gravity({0, 0, 0});
  sim.set_velocity(0, {0, 0, 0});
  sim.step(1);
  // the ball is at z = 0.0201, so its centre is 0.0251 from the rim point (0.1, 0, 0): no contact
  EXPECT_EQ(sim.wall_force(0).x, 0.0);
  sim.set_velocity(0, {-0.5, 0, -1.0});
  sim.step(3000);
  EXPECT_GT(sim.velocity(0).x, 0.0) << "the rim pushed it back out";
}

TEST(Plate, MovingDiscCarriesTheBallAtItsSpeed) {
  const auto ball = one_ball(0.0, 0.05);
  Simulation& sim = *ball;
  sim.step(30000);  // the plate rises 1.5 cm; the ball rides on it
  EXPECT_NEAR(sim.velocity(0).z, 0.05, 1e-3);
  EXPECT_NEAR(sim.walls()[0].point.z, 0.015, 1e-9);
  EXPECT_NEAR(sim.position(0).z - sim.walls()[0].point.z, 0.02, 2e-3);
}

}  // namespace
}  // namespace dem
