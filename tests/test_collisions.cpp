// Binary collisions against the linear spring(-dashpot) solution.
// Ball-ball: m* = m/2; ball-wall: m* = m. Contact time pi*sqrt(m*/kn) (undamped).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "engine/simulation.hpp"

namespace dem {
namespace {

constexpr double kRadius = 0.05, kDensity = 2600.0, kKn = 1.0e5, kV = 0.5;
double sphere_mass() {
  return kDensity * 4.0 / 3.0 * M_PI * std::pow(kRadius, 3);
}

struct Collision {
  double duration;      // from the gap closing to the gap opening (interpolated), s
  double energy_ratio;  // kinetic energy after / before
  double speed_ratio;   // normal speed after / before (restitution)
};

// Analytic restitution and duration of the linear spring-dashpot when the total normal force
// is cut off at zero (no tension): the contact ends where kn*x + cn*x' = 0, i.e.
// wd*t = pi - atan(2 z sqrt(1-z^2) / (1 - 2 z^2)) (z = damping ratio).
struct Analytic {
  double duration, restitution;
};
Analytic no_tension_solution(double beta, double m_eff) {
  const double w = std::sqrt(kKn / m_eff), wd = w * std::sqrt(1 - beta * beta);
  const double phase =
      M_PI - std::atan2(2 * beta * std::sqrt(1 - beta * beta), 1 - 2 * beta * beta);
  const double t = phase / wd;
  const double speed =
      std::exp(-beta * w * t) * std::abs(wd * std::cos(wd * t) - beta * w * std::sin(wd * t)) / wd;
  return {t, speed};
}

SimulationConfig config(double dt) {
  SimulationConfig c;
  c.domain = {{-1, -1, -1}, {1, 1, 1}};
  c.gravity = {0, 0, 0};
  c.time_step = dt;
  c.skin = 0.01;
  return c;
}

// Gap of the pair / to the wall over time; crossing times by linear interpolation.
template <class GapFn, class SpeedFn>
Collision run_collision(Simulation& sim, GapFn gap, SpeedFn normal_speed, double ke_before,
                        double v_before, double duration_estimate) {
  const double dt = sim.config().time_step;
  double t_in = -1, t_out = -1, prev = gap(), t_prev = sim.time();
  const auto max_steps = std::uint64_t(4 * duration_estimate / dt) + 400;
  for (std::uint64_t s = 0; s < max_steps && t_out < 0; ++s) {
    sim.step();
    const double g = gap(), t = sim.time();
    if (prev > 0 && g <= 0) t_in = t_prev + (t - t_prev) * prev / (prev - g);
    if (prev <= 0 && g > 0 && t_in >= 0) t_out = t_prev + (t - t_prev) * (-prev) / (g - prev);
    prev = g, t_prev = t;
  }
  sim.step(5);  // well clear of the contact
  const double ke_after = sim.energies().kinetic_sand;
  return {t_out - t_in, ke_after / ke_before, std::abs(normal_speed()) / v_before};
}

Collision ball_ball(double steps_per_contact, double beta) {
  const double m_eff = sphere_mass() / 2;
  const double tc = M_PI * std::sqrt(m_eff / kKn);
  Simulation sim(config(tc / steps_per_contact));
  sim.set_contact(0, 0, PairParams::given(kKn, kKn / 10, 0.5, beta, beta));
  const auto a = sim.add_sphere({{-kRadius - 0.002, 0, 0}, {kV, 0, 0}, {}, kRadius, kDensity, 0});
  const auto b = sim.add_sphere({{kRadius + 0.002, 0, 0}, {-kV, 0, 0}, {}, kRadius, kDensity, 0});
  const double ke0 = sim.energies().kinetic_sand;
  auto gap = [&] { return sim.position(b).x - sim.position(a).x - 2 * kRadius; };
  auto speed = [&] { return sim.velocity(b).x - sim.velocity(a).x; };
  return run_collision(sim, gap, speed, ke0, 2 * kV, tc);
}

Collision ball_wall(double steps_per_contact, double beta) {
  const double tc = M_PI * std::sqrt(sphere_mass() / kKn);
  Simulation sim(config(tc / steps_per_contact));
  sim.set_contact(0, 0, PairParams::given(kKn, kKn / 10, 0.5, beta, beta));
  sim.add_plane({{0, 0, 0}, {0, 0, 1}, 0});
  const auto a = sim.add_sphere({{0, 0, kRadius + 0.002}, {0, 0, -kV}, {}, kRadius, kDensity, 0});
  const double ke0 = sim.energies().kinetic_sand;
  auto gap = [&] { return sim.position(a).z - kRadius; };
  auto speed = [&] { return sim.velocity(a).z; };
  return run_collision(sim, gap, speed, ke0, kV, tc);
}

TEST(BallBall, UndampedDurationAndEnergy) {  // 50 and 100 steps per contact
  const double tc = M_PI * std::sqrt(sphere_mass() / 2 / kKn);
  const Collision c50 = ball_ball(50, 0.0), c100 = ball_ball(100, 0.0), c200 = ball_ball(200, 0.0);
  std::printf(
      "ball-ball duration/tc: %.5f (50), %.5f (100), %.5f (200); 1-KE ratio: %.2e %.2e %.2e\n",
      c50.duration / tc, c100.duration / tc, c200.duration / tc, 1 - c50.energy_ratio,
      1 - c100.energy_ratio, 1 - c200.energy_ratio);
  EXPECT_NEAR(c50.duration / tc, 1.0, 0.02);
  EXPECT_NEAR(c100.duration / tc, 1.0, 0.01);
  EXPECT_NEAR(c50.energy_ratio, 1.0, 1e-3);
  EXPECT_NEAR(c100.energy_ratio, 1.0, 1e-3);
  // converging as the step shrinks
  EXPECT_LT(std::abs(c100.energy_ratio - 1.0), std::abs(c50.energy_ratio - 1.0) + 1e-15);
  EXPECT_LT(std::abs(c200.energy_ratio - 1.0), std::abs(c100.energy_ratio - 1.0) + 1e-15);
  EXPECT_LT(std::abs(c200.duration / tc - 1.0), std::abs(c50.duration / tc - 1.0) + 1e-12);
}

TEST(BallWall, UndampedDurationAndEnergy) {
  const double tc = M_PI * std::sqrt(sphere_mass() / kKn);
  const Collision c50 = ball_wall(50, 0.0), c100 = ball_wall(100, 0.0), c200 = ball_wall(200, 0.0);
  std::printf(
      "ball-wall duration/tc: %.5f (50), %.5f (100), %.5f (200); 1-KE ratio: %.2e %.2e %.2e\n",
      c50.duration / tc, c100.duration / tc, c200.duration / tc, 1 - c50.energy_ratio,
      1 - c100.energy_ratio, 1 - c200.energy_ratio);
  EXPECT_NEAR(c50.duration / tc, 1.0, 0.02);
  EXPECT_NEAR(c100.duration / tc, 1.0, 0.01);
  EXPECT_NEAR(c50.energy_ratio, 1.0, 1e-3);
  EXPECT_LT(std::abs(c200.energy_ratio - 1.0), std::abs(c50.energy_ratio - 1.0) + 1e-15);
}

// With a dashpot the total normal force reaches zero before the overlap does (no tension):
// compared with that case's own analytic solution (no_tension_solution), at 100 steps/contact.
// The classic exp(-pi b / sqrt(1-b^2)) holds only if the force may turn tensile; the test also
// checks that our result is NOT that (the cut-off is real).
class Restitution : public ::testing::TestWithParam<double> {};

TEST_P(Restitution, BallBallMatchesNoTensionSolution) {
  const double beta = GetParam();
  const Analytic a = no_tension_solution(beta, sphere_mass() / 2);
  const Collision c = ball_ball(100, beta);
  std::printf("beta %.2f ball-ball e = %.5f, no-tension solution %.5f, tensile formula %.5f\n",
              beta, c.speed_ratio, a.restitution,
              std::exp(-M_PI * beta / std::sqrt(1 - beta * beta)));
  EXPECT_NEAR(c.speed_ratio / a.restitution, 1.0, 0.01) << "beta " << beta;
  const double tensile = std::exp(-M_PI * beta / std::sqrt(1 - beta * beta));
  EXPECT_GT(c.speed_ratio, tensile) << "the no-tension cut-off must leave more energy";
}

TEST_P(Restitution, BallWallMatchesNoTensionSolution) {
  const double beta = GetParam();
  const Analytic a = no_tension_solution(beta, sphere_mass());
  const Collision c = ball_wall(100, beta);
  std::printf("beta %.2f ball-wall e = %.5f, no-tension solution %.5f\n", beta, c.speed_ratio,
              a.restitution);
  EXPECT_NEAR(c.speed_ratio / a.restitution, 1.0, 0.01) << "beta " << beta;
}

INSTANTIATE_TEST_SUITE_P(Dashpot, Restitution, ::testing::Values(0.05, 0.3));

}  // namespace
}  // namespace dem
