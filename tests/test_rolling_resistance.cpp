// PFC's rolling resistance (rrlinear, kernels/contact_law.hpp rolling_resistance): the rolling
// spring kr = ks rbar^2 on the relative bend rotation, capped at mu_r rbar kn g; a sphere rolling
// on a floor decelerates at 5/7 mu_r g (the capped moment), stops where that says and stays; a
// pair's moments are equal and opposite (angular momentum kept); the springs survive rebuilds and
// checkpoints bitwise.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <memory>

#include "engine/checkpoint.hpp"
#include "engine/simulation.hpp"
#include "kernels/kinematics.hpp"
#include "support.hpp"

namespace dem {
namespace {

constexpr LawTerms kRollingTerms{true, true, false, true};

TEST(RollingResistance, SpringFollowsTheBendRotationAndIsCappedAtMuRRbarKnG) {
  const double r1 = 0.02, r2 = 0.03, g = 1e-4, kn = 1e5, ks = 2e4, mu_r = 0.1, w = 3.0, dt = 1e-5;
  const double rbar = r1 * r2 / (r1 + r2);  // rrlinear's, not the deformability rule's min(r)
  const double kr = ks * rbar * rbar, cap = mu_r * rbar * kn * g;
  const ParamsOf<double> q = params_of(PairParams::given(kn, ks, 0.5).with_rolling_friction(mu_r));
  SphereState<double> a{{0, 0, 0}, {}, {}, r1, 1.0}, b{{0, 0, r1 + r2 - g}, {}, {}, r2, 1.0};
  b.spin = {w, 0, 5 * w};  // a bend about x and a twist about n = z (which rolling ignores)
  Vec3d shear{}, roll{};
  const int elastic_steps = int(cap / (kr * w * dt));  // steps until the spring reaches the cap
  ASSERT_GT(elastic_steps, 20);
  for (int k = 1; k <= elastic_steps; ++k) {
    const PairOutput<double> out =
        sphere_sphere_contact<double, kRollingTerms>(a, b, q, shear, dt, BallBallRule::ball, &roll);
    // the moment on a follows b's relative rotation (it drags a along), linear in the angle
    ASSERT_NEAR(out.rolling.x, kr * w * dt * k, 1e-12 * cap) << "step " << k;
    ASSERT_EQ(out.rolling.y, 0.0);
    ASSERT_NEAR(out.rolling.z, 0.0, 1e-18) << "the twist is not resisted";
    ASSERT_EQ(out.rolling.x, roll.x);
  }
  for (int k = 0; k < 100; ++k)
    sphere_sphere_contact<double, kRollingTerms>(a, b, q, shear, dt, BallBallRule::ball, &roll);
  EXPECT_NEAR(std::sqrt(norm2(roll)), cap, 1e-12 * cap) << "capped at mu_r rbar kn g";
  // reversing the relative rotation unloads the spring elastically from the cap
  b.spin = {-w, 0, 0};
  sphere_sphere_contact<double, kRollingTerms>(a, b, q, shear, dt, BallBallRule::ball, &roll);
  EXPECT_NEAR(roll.x, cap - kr * w * dt, 1e-12 * cap);
  // an open contact drops it
  b.position.z = r1 + r2 + 1e-6;
  const PairOutput<double> open =
      sphere_sphere_contact<double, kRollingTerms>(a, b, q, shear, dt, BallBallRule::ball, &roll);
  EXPECT_EQ(norm2(roll), 0.0);
  EXPECT_EQ(norm2(open.rolling), 0.0);
}

struct Rolled {
  double stop_time, distance, speed_after;
};

// A sphere rolling without slip on a floor at v0; mu_r as given. Returns when it first stops
// (v <= 0), how far it went, and its largest speed over the next 0.2 s.
Rolled roll_on_floor(double mu_r, double v0, double until) {
  const double r = 0.05, rho = 2600, kn = 1e6, mu = 0.5;
  const double m = rho * 4.0 / 3.0 * M_PI * r * r * r;
  SimulationConfig c;
  c.domain = {{-1, -1, -1}, {3, 1, 1}};
  c.time_step = M_PI * std::sqrt(m / kn) / 100;
  Simulation sim(c);
  sim.set_contact(0, 0, PairParams::given(kn, kn / 10, mu).with_rolling_friction(mu_r));
  sim.add_plane({{0, 0, 0}, {0, 0, 1}, 0});
  const double rest = r - m * kGravity / kn;  // at its static overlap
  const auto id = sim.add_sphere({{0, 0, rest}, {v0, 0, 0}, {0, v0 / r, 0}, r, rho, 0});
  Rolled out{-1, 0, 0};
  double prev = v0, t_prev = 0, x_prev = 0;
  while (sim.time() < until) {
    sim.step();
    const double v = sim.velocity(id).x, x = sim.position(id).x;
    if (out.stop_time < 0 && v <= 0) {
      const double f = prev / (prev - v);  // where v crossed zero
      out.stop_time = t_prev + (sim.time() - t_prev) * f;
      out.distance = x_prev + (x - x_prev) * f;
      until = sim.time() + 0.2;
    } else if (out.stop_time >= 0) {
      out.speed_after = std::max(out.speed_after, std::abs(v));
    }
    prev = v, t_prev = sim.time(), x_prev = x;
  }
  if (out.stop_time < 0) out.distance = sim.position(id).x, out.speed_after = sim.velocity(id).x;
  return out;
}

TEST(RollingResistance, RollingSphereOnAFloorStopsWhereTheCappedMomentSays) {
  // With the moment at its cap M = mu_r r m g (rbar = r against a wall, kn g = m g) and no slip,
  // m a = F, I dw/dt = -F r - M, a = r dw/dt: a = -5/7 mu_r g.
  const double mu_r = 0.1, v0 = 1.0;
  const double a = 5.0 / 7.0 * mu_r * kGravity;
  const double t_stop = v0 / a, d_stop = v0 * v0 / (2 * a);
  const Rolled rolled = roll_on_floor(mu_r, v0, 2 * t_stop);
  std::printf(
      "stopped at t = %.4f s (analytic %.4f), after %.4f m (analytic %.4f); largest speed "
      "over the next 0.2 s %.2e m/s\n",
      rolled.stop_time, t_stop, rolled.distance, d_stop, rolled.speed_after);
  ASSERT_GT(rolled.stop_time, 0) << "never stopped";
  EXPECT_NEAR(rolled.stop_time / t_stop, 1.0, 0.01);
  EXPECT_NEAR(rolled.distance / d_stop, 1.0, 0.01);
  EXPECT_LT(rolled.speed_after, 0.01 * v0) << "the spring holds it once stopped";
  // the negative control: without rolling resistance the sphere rolls on at v0
  const Rolled free = roll_on_floor(0.0, v0, t_stop);
  EXPECT_LT(free.stop_time, 0);
  EXPECT_NEAR(free.speed_after, v0, 1e-3 * v0);
}

// Zero gravity, no walls, one material (kn 1e5, ks 2e4 N/m, no dashpots), dt 2e-6 s.
std::unique_ptr<Simulation> in_empty_space(double friction, double mu_r) {
  SimulationConfig c;
  c.domain = {{-1, -1, -1}, {1, 1, 1}};
  c.gravity = {0, 0, 0};
  c.time_step = 2e-6;
  auto sim = std::make_unique<Simulation>(c);
  sim->set_contact(0, 0, PairParams::given(1e5, 2e4, friction).with_rolling_friction(mu_r));
  return sim;
}

TEST(RollingResistance, APairsMomentsAreEqualAndOppositeSoAngularMomentumIsKept) {
  // Two spheres pressed together in zero gravity, spinning differently: the contact's forces
  // (normal, shear) and rolling moments change each sphere's spin; the total angular momentum
  // about the origin (orbital + spin) stays what it was.
  // Frictionless, only the rolling moment changes the relative bend spin (across n): it stays
  // without rolling resistance and falls with it (its share of |w_b - w_a|, after over before).
  double bend_left[2] = {0, 0};
  for (const double mu_r : {0.0, 0.3}) {
    auto space = in_empty_space(0.0, mu_r);
    Simulation& sim = *space;
    const auto a = sim.add_sphere({{0, 0, 0}, {0, 0, 0.002}, {30, -10, 5}, 0.02, 2600, 0});
    const auto b = sim.add_sphere({{0, 0, 0.05 - 2e-4}, {}, {-20, 40, 0}, 0.03, 2600, 0});
    auto bend = [&] {  // n stays z: the spheres move along it only
      const Vec3d w = sim.angular_velocity(b) - sim.angular_velocity(a);
      return std::sqrt(w.x * w.x + w.y * w.y);
    };
    const double bend0 = bend();
    sim.step(3000);
    bend_left[mu_r > 0] = bend() / bend0;
  }
  std::printf("relative bend spin left: %.6f without rolling resistance, %.6f with\n", bend_left[0],
              bend_left[1]);
  EXPECT_NEAR(bend_left[0], 1.0, 1e-12);
  EXPECT_LT(bend_left[1], 0.97) << "the rolling moment resists the relative rotation";
  for (const double mu_r : {0.0, 0.3}) {
    auto space = in_empty_space(0.5, mu_r);
    Simulation& sim = *space;
    const double r1 = 0.02, r2 = 0.03, rho = 2600;
    const auto a = sim.add_sphere({{0, 0, 0}, {0.01, 0, 0.02}, {30, -10, 5}, r1, rho, 0});
    const auto b = sim.add_sphere({{0.001, 0.002, r1 + r2 - 2e-4}, {}, {-20, 40, 0}, r2, rho, 0});
    auto angular_momentum = [&] {
      Vec3d total{};
      for (const auto id : {a, b}) {
        const double r = id == a ? r1 : r2, m = rho * 4.0 / 3.0 * M_PI * r * r * r;
        total += m * cross(sim.position(id), sim.velocity(id)) +
                 (0.4 * m * r * r) * sim.angular_velocity(id);
      }
      return total;
    };
    const Vec3d before = angular_momentum();
    const Vec3d spin_before = sim.angular_velocity(a);
    sim.step(3000);
    const Vec3d after = angular_momentum();
    const double scale = std::sqrt(norm2(before));
    const double change = std::sqrt(norm2(sim.angular_velocity(a) - spin_before));
    std::printf("mu_r %.1f: |L| %.6e, change %.2e (relative), a's spin changed by %.3f rad/s\n",
                mu_r, scale, std::sqrt(norm2(after - before)) / scale, change);
    EXPECT_LT(std::sqrt(norm2(after - before)), 1e-9 * scale);
    EXPECT_GT(change, 1.0) << "the contact did act on the spins";
  }
}

// A small bed settling with rolling resistance: the rolling springs are carried through
// rebuilds and a checkpoint, so a restored run continues bitwise (both thread counts).
TEST(RollingResistance, SpringsSurviveRebuildsAndCheckpointsBitwise) {
  auto sim = std::make_unique<Simulation>(test::pile_config(2));
  sim->set_contact(0, 0, PairParams::given(2e4, 2e3, 0.5, 0.2, 0.2).with_rolling_friction(0.2));
  sim->set_contact(0, 1,
                   PairParams::deformability(3e5, 10, 0.5, 0.05, 0.05).with_rolling_friction(0.1));
  sim->set_contact(1, 1, PairParams::given(2e4, 2e3, 0.5));
  test::pour_pile(*sim);
  sim->add_large_sphere({{0.15, 0.15, 0.35}, {0.1, 0, -2.0}, {}, 0.05, 1.0, 1, false, 0.0});
  sim->step(500);
  const SimulationState st = sim->capture_state();
  auto rolling = [](double x, double y, double z) { return x != 0.0 || y != 0.0 || z != 0.0; };
  std::size_t pairs = 0, walls = 0, bodies = 0;
  for (const auto& h : st.pair_history) pairs += rolling(h.rx, h.ry, h.rz);
  for (const auto& h : st.wall_history) walls += rolling(h.rolling.x, h.rolling.y, h.rolling.z);
  for (const auto& h : st.body_history) bodies += rolling(h.rolling.x, h.rolling.y, h.rolling.z);
  std::printf("rolling springs: %zu of %zu pairs, %zu of %zu walls, %zu of %zu rock contacts\n",
              pairs, st.pair_history.size(), walls, st.wall_history.size(), bodies,
              st.body_history.size());
  ASSERT_GT(pairs, 50u);
  ASSERT_GT(walls, 10u);
  ASSERT_GT(bodies, 0u);
  sim->rebuild_now(Ordering::morton);  // what the restore does first
  const Checkpoint cp = decode_checkpoint(encode_checkpoint(st, "{}"), "memory");
  for (const int threads : {1, 2}) {
    Simulation restored(cp.state, threads);
    ASSERT_EQ(test::state_by_id(restored), test::state_by_id(*sim));
  }
  Simulation restored(cp.state, 1);
  const auto rebuilds = sim->rebuilds();
  sim->step(1500);
  restored.step(1500);
  EXPECT_GT(sim->rebuilds(), rebuilds + 2);
  EXPECT_EQ(test::state_by_id(restored), test::state_by_id(*sim));
  // the negative control: restored without the rolling springs, it goes elsewhere
  SimulationState without = cp.state;
  for (auto& h : without.pair_history) h.rx = h.ry = h.rz = 0;
  Simulation forgetful(without, 1);
  forgetful.step(1500);
  EXPECT_NE(test::state_by_id(forgetful), test::state_by_id(*sim));
}

}  // namespace
}  // namespace dem
