// The law alone (kernels/contact_law.hpp): shear spring below and above the Coulomb limit,
// no tension, history dropped on opening, spring kept in the tangent plane.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "kernels/contact_law.hpp"
#include "kernels/kinematics.hpp"

namespace dem {
namespace {

const ContactCoefficients<double> kCoef{1e6, 2e5, 0.5, 0.0, 0.0};

TEST(ShearSpring, BelowCoulombLimitIsKsTimesDisplacement) {
  const double dt = 1e-5, vt = 0.01, overlap = 1e-3;  // limit mu kn g = 500 N
  ContactPoint<double> c{{0, 0, 1}, overlap, {vt, 0, 0}};
  Vec3d spring{};
  const int steps = 100;  // displacement 1e-5 m -> ks * u = 2 N
  ContactForce<double> f{};
  for (int s = 0; s < steps; ++s) f = linear_contact(c, kCoef, spring, dt);
  EXPECT_NEAR(spring.x, 2e5 * vt * dt * steps, 1e-9);
  EXPECT_NEAR(f.force.z, -1e6 * overlap, 1e-9);  // normal force on self points away from partner
  EXPECT_NEAR(f.shear.x, spring.x, 1e-12);
}

TEST(ShearSpring, AboveCoulombLimitSlidesAtMuFn) {
  const double dt = 1e-5, vt = 1.0, overlap = 1e-4;  // limit 50 N reached after 25 steps
  ContactPoint<double> c{{0, 0, 1}, overlap, {vt, 0, 0}};
  Vec3d spring{};
  for (int s = 0; s < 200; ++s) linear_contact(c, kCoef, spring, dt);
  EXPECT_NEAR(std::sqrt(norm2(spring)), 0.5 * 1e6 * overlap, 1e-9);
  EXPECT_GT(spring.x, 0.0);
}

TEST(NormalForce, NeverTensileAndHistoryDroppedWhenOpen) {
  ContactCoefficients<double> k = kCoef;
  k.normal_damping = 1e3;
  // separating fast with a small overlap: kn g - cn vn < 0 -> force 0, not tensile
  ContactPoint<double> c{{0, 0, 1}, 1e-6, {0, 0, 1.0}};
  Vec3d spring{1, 0, 0};
  ContactForce<double> f = linear_contact(c, k, spring, 1e-5);
  EXPECT_GE(-f.force.z, 0.0);
  EXPECT_EQ(f.force.z, 0.0);
  c.overlap = -1e-6;  // open
  f = linear_contact(c, k, spring, 1e-5);
  EXPECT_EQ(spring.x, 0.0);
  EXPECT_EQ(f.force.x, 0.0);
  EXPECT_EQ(f.force.z, 0.0);
}

TEST(ShearSpring, RotatedIntoTangentPlaneKeepingMagnitude) {
  const Vec3d spring{3, 0, 0};
  const double a = 0.3;
  const Vec3d n{std::sin(a), 0, std::cos(a)};  // the normal turned by 0.3 rad
  const Vec3d r = rotate_into_tangent_plane(spring, n);
  EXPECT_NEAR(dot(r, n), 0.0, 1e-14);
  EXPECT_NEAR(std::sqrt(norm2(r)), 3.0, 1e-14);
}

TEST(Stiffness, DeformabilityRule) {
  // kn = pi rbar^2 E / L, ks = kn / kappa; ball-ball rbar = min(r1, r2), L = r1 + r2
  const StiffnessRule<double> rule{0, 0, 30e6, 0.1};
  double kn, ks;
  pair_stiffness(rule, 0.03, 0.03 + 0.06, kn, ks);
  EXPECT_NEAR(kn, M_PI * 0.03 * 0.03 * 30e6 / 0.09, 1e-6);
  EXPECT_NEAR(ks, kn / 10, 1e-9);
}

}  // namespace
}  // namespace dem

namespace dem {
namespace {

// The ball-ball law as the spec writes it, step by step (n first, then the contact point's
// velocities, the spring projected and rescaled, Coulomb, dashpots): the kernel's rearranged
// form (sphere_sphere_contact: the turn and the relative velocity from the branch vector, the
// Coulomb factor last) must give the same to round-off.
PairOutput<double> straightforward_contact(const SphereState<double>& a,
                                           const SphereState<double>& b, const PairParams& q,
                                           Vec3d& spring, double dt) {
  const Vec3d branch = b.position - a.position;
  const double d = std::sqrt(norm2(branch)), g = a.radius + b.radius - d, h = 0.5 * g;
  const Vec3d n = (1.0 / d) * branch;
  const Vec3d va = a.velocity + cross(a.spin, (a.radius - h) * n);
  const Vec3d vb = b.velocity - cross(b.spin, (b.radius - h) * n);
  const Vec3d rel = vb - va;
  const double vn = dot(rel, n);
  const Vec3d vt = rel - vn * n;
  const double mc = 1.0 / (a.inv_mass + b.inv_mass), kn = q.stiffness.kn0, ks = q.stiffness.ks0;
  const double fn = std::max(kn * g - q.normal_gamma * mc * vn, 0.0);
  const Vec3d projected = spring - dot(spring, n) * n;
  const double p2 = norm2(projected);
  Vec3d s = (p2 > 0.0 ? std::sqrt(norm2(spring) / p2) : 0.0) * projected + (ks * dt) * vt;
  const double limit = q.friction * kn * g;
  const bool slipping = norm2(s) > limit * limit;
  if (slipping) s = (limit / std::sqrt(norm2(s))) * s;
  const bool touching = g > 0.0;
  if (!touching) s = {};
  spring = s;
  const Vec3d shear = s + ((slipping || !touching ? 0.0 : q.shear_gamma * mc)) * vt;
  return {shear - (touching ? fn : 0.0) * n, cross(n, shear), h};
}

TEST(BallBall, RearrangedLawEqualsTheStraightforwardOneToRoundOff) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const PairParams q = PairParams::given(2e6, 2e5, 0.5).with_mass_damping(190, 95);
  double worst = 0.0;
  int slipped = 0, open = 0;
  for (int t = 0; t < 20000; ++t) {
    SphereState<double> a, b;
    a.radius = 0.03 + 0.015 * (1 + u(rng)), b.radius = 0.03 + 0.015 * (1 + u(rng));
    a.inv_mass = 1 / (1 + 0.5 * u(rng)), b.inv_mass = 1 / (1 + 0.5 * u(rng));
    a.position = {u(rng), u(rng), u(rng)};
    Vec3d dir{u(rng), u(rng), u(rng)};
    dir = (1 / std::sqrt(norm2(dir))) * dir;
    b.position = a.position + (a.radius + b.radius) * (1 - 1e-4 * (1 + 1.2 * u(rng))) * dir;
    a.velocity = {u(rng), u(rng), u(rng)}, b.velocity = {u(rng), u(rng), u(rng)};
    a.spin = {10 * u(rng), 10 * u(rng), 10 * u(rng)},
    b.spin = {10 * u(rng), 10 * u(rng), 10 * u(rng)};
    Vec3d s1{u(rng), u(rng), u(rng)};
    if (t % 3 == 0) s1 = 20.0 * s1;  // beyond the Coulomb limit
    if (t % 7 == 0) s1 = {};         // a new contact
    Vec3d s2 = s1;
    const PairOutput<double> got = sphere_sphere_contact(a, b, params_of(q), s1, 2e-5);
    const PairOutput<double> want = straightforward_contact(a, b, q, s2, 2e-5);
    const double scale = std::sqrt(norm2(want.force)) + 1e-300;
    worst = std::max({worst, std::sqrt(norm2(got.force - want.force)) / scale,
                      std::sqrt(norm2(got.moment - want.moment)) / scale,
                      std::sqrt(norm2(s1 - s2)) / scale});
    EXPECT_EQ(got.half_overlap, want.half_overlap);
    slipped += norm2(s2) > 0.0 && t % 3 == 0;
    open += want.half_overlap <= 0.0;
  }
  EXPECT_LT(worst, 1e-12);
  EXPECT_GT(slipped, 1000);  // the draws reach both sides of the limit and open contacts
  EXPECT_GT(open, 1000);
}

}  // namespace
}  // namespace dem
