// A large body's contact force apart by source (the sand's, the walls', the other bodies'), the
// sum of the sand's normal forces, the sand-rock stiffness rule the engine feeds each contact
// (ball-ball or facet), a locally damped body in free fall (analytic), and the settling measure
// (unbalanced force over weight).
#include <gtest/gtest.h>

#include <cmath>

#include "engine/simulation.hpp"

namespace dem {
namespace {

constexpr double kEstar = 30e6, kKappa = 10.0;

SimulationConfig config(double dt, Vec3d g = {0, 0, 0}) {
  SimulationConfig c;
  c.domain = {{-2, -2, 0}, {2, 2, 4}};
  c.gravity = g;
  c.time_step = dt;
  c.skin = 0.01;
  c.materials = 2;
  return c;
}

// One grain pressed against a kinematic large sphere at overlap g, nothing moving: the grain's
// normal force is kn g with the rule's kn.
double pressed_grain_force(bool facet, double r, double R, double g) {
  Simulation sim(config(1e-7));
  sim.set_contact(0, 0, PairParams::deformability(kEstar, kKappa, 0.5));
  sim.set_contact(0, 1, PairParams::deformability(kEstar, kKappa, 0.5));
  sim.set_contact(1, 1, PairParams::deformability(kEstar, kKappa, 0.5));
  const Vec3d centre{0, 0, 2};
  sim.add_sphere({centre + Vec3d{0, 0, -(R + r - g)}, {}, {}, r, 2600, 0});
  const BodyId b = sim.add_large_sphere({centre, {}, {}, R, 1000.0, 1, true, 0.0, facet});
  sim.step(1);
  const LargeBody& body = sim.body(b);
  EXPECT_EQ(body.sand_contacts, 1);
  EXPECT_EQ(body.wall_contacts, 0);
  EXPECT_DOUBLE_EQ(body.wall_force.z, 0.0);
  // the sum of normal magnitudes is the one contact's normal force; the resultant is the sand's
  EXPECT_NEAR(body.sand_normal_sum, std::abs(body.sand_force.z), 1e-9 * body.sand_normal_sum);
  EXPECT_EQ(body.contact_force.z, body.sand_force.z);
  return body.sand_force.z;  // pushes the body up
}

TEST(BodyStiffness, BallBallAndFacetRulesGiveTheirStiffness) {
  const double r = 0.045, R = 0.5, g = 1e-4;
  const double ball = pressed_grain_force(false, r, R, g);
  const double facet = pressed_grain_force(true, r, R, g);
  // kn = pi rbar^2 E* / L: ball-ball rbar = r, L = r + R; facet rbar = L = r
  EXPECT_NEAR(ball, M_PI * r * r * kEstar / (r + R) * g, 1e-6 * ball);
  EXPECT_NEAR(facet, M_PI * r * kEstar * g, 1e-6 * facet);
  EXPECT_GT(facet / ball, 10.0);
}

// The radii the engine feeds the deformability rule, contact type by contact type (the formula
// alone is tested in test_contact_law): two unequal grains, rbar = the smaller radius and
// L = r1 + r2; a grain on a wall, rbar = L = r. Nothing moving, one step: the normal force is
// kn g.
TEST(BodyStiffness, SandSandAndSandWallContactsTakeTheirRadii) {
  const double r1 = 0.02, r2 = 0.035, g = 1e-4;
  Simulation sim(config(1e-7));
  for (int a = 0; a < 2; ++a)
    for (int b = a; b < 2; ++b)
      sim.set_contact(a, b, PairParams::deformability(kEstar, kKappa, 0.5));
  sim.add_plane({{0, 0, 0}, {0, 0, 1}, 1});
  const ParticleId on_wall = sim.add_sphere({{-1, 0, r1 - g}, {}, {}, r1, 2600, 0});
  const ParticleId a = sim.add_sphere({{1, 0, 2}, {}, {}, r1, 2600, 0});
  const ParticleId b = sim.add_sphere({{1, 0, 2 + r1 + r2 - g}, {}, {}, r2, 2600, 0});
  sim.step(1);
  const double kn_pair = M_PI * r1 * r1 * kEstar / (r1 + r2), kn_wall = M_PI * r1 * kEstar;
  EXPECT_NEAR(-sim.force(a).z, kn_pair * g, 1e-6 * kn_pair * g);
  EXPECT_NEAR(sim.force(b).z, kn_pair * g, 1e-6 * kn_pair * g);
  EXPECT_NEAR(sim.force(on_wall).z, kn_wall * g, 1e-6 * kn_wall * g);  // (no gravity here)
}

TEST(BodyForces, ARockOnTheFloorIsCarriedByTheWallNotTheSand) {
  const double R = 0.5, M = 1145.0, g = 9.8;
  Simulation sim(config(2e-5, {0, 0, -g}));
  sim.set_contact(1, 1, PairParams::deformability(kEstar, kKappa, 0.5, 0.5, 0.5));
  sim.set_contact(0, 1, PairParams::deformability(kEstar, kKappa, 0.5, 0.5, 0.5));
  sim.set_contact(0, 0, PairParams::deformability(kEstar, kKappa, 0.5, 0.5, 0.5));
  sim.add_plane({{0, 0, 0}, {0, 0, 1}, 1});
  // one grain far away (the engine wants sand), the rock touching the floor
  sim.add_sphere({{1.5, 1.5, 0.05}, {}, {}, 0.05, 2600, 0});
  const BodyId b = sim.add_large_sphere({{0, 0, R - 1e-4}, {}, {}, R, M, 1, false, 0.0});
  sim.step(20000);  // the dashpot (beta 0.5) settles it
  const LargeBody& rock = sim.body(b);
  EXPECT_EQ(rock.sand_contacts, 0);
  EXPECT_EQ(rock.sand_force.z, 0.0);
  EXPECT_EQ(rock.wall_contacts, 1);
  EXPECT_NEAR(rock.wall_force.z, M * g, 1e-3 * M * g);  // the floor carries its weight
  EXPECT_NEAR(rock.contact_force.z, rock.wall_force.z, 1e-12);
}

TEST(BodyForces, LocallyDampedBodyFallsWithReducedGravity) {
  // Free fall, force and velocity both down: PFC local damping takes alpha |F| off the force,
  // so v(t) = -(1 - alpha) g t after the first step (at v = 0 the damping has no direction).
  const double alpha = 0.3, g = 9.8, dt = 1e-4;
  Simulation sim(config(dt, {0, 0, -g}));
  sim.set_contact(0, 0, PairParams::deformability(kEstar, kKappa, 0.5));
  sim.set_contact(0, 1, PairParams::deformability(kEstar, kKappa, 0.5));
  sim.set_contact(1, 1, PairParams::deformability(kEstar, kKappa, 0.5));
  sim.add_sphere({{1.5, 1.5, 0.05}, {}, {}, 0.05, 2600, 0});
  const BodyId b = sim.add_large_sphere({{0, 0, 3.0}, {}, {}, 0.5, 1000.0, 1, false, alpha});
  const BodyId free = sim.add_large_sphere({{-1.2, -1.2, 3.0}, {}, {}, 0.5, 1000.0, 1, false, 0.0});
  sim.step(1000);
  const double t = sim.time();
  EXPECT_NEAR(sim.body(free).velocity.z, -g * t, 1e-9);
  EXPECT_NEAR(sim.body(b).velocity.z, -(1 - alpha) * g * t, 0.5 * g * dt);
}

// A kinematic body has prescribed motion: against another prescribed motion (a wall, a second
// kinematic body) there is no contact mass to damp with, so there is no contact; against a grain
// the contact mass is the grain's. Before: a kinematic body on a wall took a contact mass of
// 1e300 (a dashpot force of ~1e150 N), two kinematic bodies 1/0 (NaN in the shear dashpot), and
// neither was caught (the finite check looked at positions and velocities only).
TEST(KinematicBodies, NoContactWithAWallOrAnotherKinematicBody) {
  Simulation sim(config(1e-5));
  const PairParams damped = PairParams::deformability(kEstar, kKappa, 0.5, 0.3, 0.3);
  sim.set_contact(0, 0, damped);
  sim.set_contact(0, 1, damped);
  sim.set_contact(1, 1, damped);
  const std::size_t floor = sim.add_plane({{0, 0, 0}, {0, 0, 1}, 1});
  sim.add_sphere({{1.5, 1.5, 0.05}, {}, {}, 0.05, 2600, 0});  // the engine wants sand
  // a kinematic rock pressed into the floor, moving down; two kinematic rocks overlapping
  const BodyId on_floor = sim.add_large_sphere({{0, 0, 0.49}, {0, 0, -1}, {}, 0.5, 1000, 1, true});
  const BodyId a = sim.add_large_sphere({{-1, 0, 2}, {0, 0, 0}, {}, 0.5, 1000, 1, true});
  const BodyId b = sim.add_large_sphere({{-1, 0, 2.99}, {0, 0, 0}, {}, 0.5, 1000, 1, true});
  ASSERT_NO_THROW(sim.step(5));
  for (const BodyId id : {on_floor, a, b}) {
    const LargeBody& body = sim.body(id);
    EXPECT_EQ(body.wall_force.x, 0.0);
    EXPECT_EQ(body.wall_force.z, 0.0) << "body " << id;
    EXPECT_EQ(body.body_force.z, 0.0) << "body " << id;
    EXPECT_EQ(body.wall_contacts, 0);
    EXPECT_TRUE(std::isfinite(norm2(body.force) + norm2(body.torque)));
  }
  EXPECT_EQ(sim.wall_force(floor).z, 0.0);
}

TEST(KinematicBodies, AGrainOnAKinematicBodyUsesTheGrainsMass) {
  // The grain resting on a kinematic body, damped at beta: its normal dashpot is
  // 2 beta sqrt(m kn) with m the grain's mass, so an approach at v gives kn g + cn v.
  const double r = 0.05, R = 0.5, g = 1e-4, v = 0.01, beta = 0.3, rho = 2600;
  Simulation sim(config(1e-9));
  sim.set_contact(0, 0, PairParams::deformability(kEstar, kKappa, 0.5, beta, beta));
  sim.set_contact(0, 1, PairParams::deformability(kEstar, kKappa, 0.5, beta, beta));
  sim.set_contact(1, 1, PairParams::deformability(kEstar, kKappa, 0.5, beta, beta));
  const Vec3d centre{0, 0, 2};
  sim.add_sphere({centre + Vec3d{0, 0, R + r - g}, {0, 0, -v}, {}, r, rho, 0});
  const BodyId id = sim.add_large_sphere({centre, {}, {}, R, 1000.0, 1, true});
  sim.step(1);
  const double m = rho * 4.0 / 3.0 * M_PI * r * r * r;
  const double kn = M_PI * r * r * kEstar / (r + R);
  const double expected = kn * g + 2 * beta * std::sqrt(m * kn) * v;  // on the body: down
  EXPECT_NEAR(-sim.body(id).sand_force.z, expected, 2e-3 * expected);
}

TEST(Settling, UnbalancedForceRatioFallsAsAPileComesToRest) {
  // A column of grains on the floor, dropped from just above contact, locally damped: the ratio
  // starts near 1 (free fall: every grain unbalanced by its weight) and falls below 1e-3.
  Simulation sim(config(1e-5, {0, 0, -9.8}));
  sim.set_contact(0, 0, PairParams::deformability(kEstar, kKappa, 0.5));
  sim.set_contact(0, 1, PairParams::deformability(kEstar, kKappa, 0.5));
  sim.set_contact(1, 1, PairParams::deformability(kEstar, kKappa, 0.5));
  sim.add_plane({{0, 0, 0}, {0, 0, 1}, 1});
  for (int k = 0; k < 5; ++k)
    sim.add_sphere({{0, 0, 0.05 + 0.1 * k + 0.001 * (k + 1)}, {}, {}, 0.05, 2600, 0});
  sim.set_local_damping(0.7);
  sim.step(1);
  EXPECT_GT(sim.unbalanced_force_ratio(), 0.9);
  sim.step(30000);
  EXPECT_LT(sim.unbalanced_force_ratio(), 1e-3);
}

}  // namespace
}  // namespace dem
