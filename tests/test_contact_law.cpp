// The law alone (kernels/contact_law.hpp): shear spring below and above the Coulomb limit,
// no tension, history dropped on opening, spring kept in the tangent plane.
#include <gtest/gtest.h>

#include <cmath>

#include "kernels/contact_law.hpp"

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
