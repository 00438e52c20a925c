// A sphere launched sliding without spin on a frictional floor: Coulomb friction mu*m*g
// decelerates it and spins it up until v = w r, at t = 2 v0 / (7 mu g) with v = 5/7 v0.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "engine/simulation.hpp"

namespace dem {
namespace {

TEST(Rolling, SlidingSphereReachesPureRollingAtFiveSevenths) {
  const double r = 0.05, rho = 2600, kn = 1e6, mu = 0.3, g = 9.8, v0 = 2.0;
  const double m = rho * 4.0 / 3.0 * M_PI * r * r * r;
  SimulationConfig c;
  c.domain = {{-1, -1, -1}, {3, 1, 1}};
  c.time_step = M_PI * std::sqrt(m / kn) / 100;  // 100 steps per normal contact period
  Simulation sim(c);
  sim.set_contact(0, 0, PairParams::given(kn, kn / 10, mu));
  sim.add_plane({{0, 0, 0}, {0, 0, 1}, 0});
  const double rest = r - m * g / kn;  // at its static overlap: no bounce
  const auto id = sim.add_sphere({{0, 0, rest}, {v0, 0, 0}, {}, r, rho, 0});

  const double t_expected = 2 * v0 / (7 * mu * g);
  double t_roll = -1, prev_slip = v0, t_prev = 0;
  // After sticking, the undamped shear spring oscillates: average v and w r over the last half.
  double v_sum = 0, wr_sum = 0;
  int samples = 0;
  while (sim.time() < 3 * t_expected) {
    sim.step();
    const double slip = sim.velocity(id).x - r * sim.angular_velocity(id).y;  // contact point speed
    if (t_roll < 0 && slip <= 0)
      t_roll = t_prev + (sim.time() - t_prev) * prev_slip / (prev_slip - slip);
    prev_slip = slip, t_prev = sim.time();
    if (sim.time() > 1.5 * t_expected)
      v_sum += sim.velocity(id).x, wr_sum += r * sim.angular_velocity(id).y, ++samples;
  }
  ASSERT_GT(t_roll, 0) << "never reached rolling";
  const double v_end = v_sum / samples, wr_end = wr_sum / samples;
  std::printf("rolling at t = %.5f s (Coulomb: %.5f s), v = %.5f m/s (5/7 v0 = %.5f), w r = %.5f\n",
              t_roll, t_expected, v_end, 5.0 / 7.0 * v0, wr_end);
  EXPECT_NEAR(t_roll / t_expected, 1.0, 0.02);
  EXPECT_NEAR(v_end / (5.0 / 7.0 * v0), 1.0, 0.01);
  EXPECT_NEAR(wr_end / v_end, 1.0, 0.005);  // rolling, not slipping
}

}  // namespace
}  // namespace dem
