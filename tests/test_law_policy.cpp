// The law's policies (kernels/contact_law.hpp, LawPolicy): each of LAMMPS's three choices alone
// against the spec's, and the LAMMPS law as a whole against an independent transcription of
// LAMMPS's algorithm (pair granular: hooke, linear_history; its own variables: the history is a
// displacement, the normal points from j to i, the force is on i).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "kernels/contact_law.hpp"

namespace dem {
namespace {

ContactCoefficients<double> coefficients(double cn, double cs) {
  return {1e6, 2e5, 0.5, cn, cs};  // kn, ks (N/m), mu, dashpots (N s/m)
}

TEST(LawPolicy, TensileNormalLetsTheDashpotPullWhileSeparating) {
  // g = 1e-6 m, separating at 1 m/s with cn = 1e3: kn g - cn vn = 1 - 1000 = -999 N
  const ContactPoint<double> c{{0, 0, 1}, 1e-6, {0, 0, 1.0}};
  constexpr LawPolicy tensile{NormalForce::tensile, FrictionCap::elastic_spring,
                              SpringFrame::every_step};
  Vec3d s1{}, s2{};
  const ContactForce<double> spec = linear_contact(c, coefficients(1e3, 0), s1, 1e-5);
  const ContactForce<double> pull = linear_contact<tensile>(c, coefficients(1e3, 0), s2, 1e-5);
  EXPECT_EQ(spec.force.z, 0.0);
  EXPECT_DOUBLE_EQ(pull.force.z, 999.0);  // on self, towards the partner: attraction
  // an open contact has no force under either
  const ContactPoint<double> open{{0, 0, 1}, -1e-6, {0, 0, 1.0}};
  EXPECT_EQ(linear_contact<tensile>(open, coefficients(1e3, 0), s2, 1e-5).force.z, 0.0);
}

TEST(LawPolicy, DampedTotalCapsSpringAndDashpotTogetherAtMuTimesTheDampedNormal) {
  // Sliding at 1 m/s along x under g = 1e-4 m, approaching at 0.1 m/s: kn g = 100 N,
  // cn vn = -30 N (Fn = 130 N), cs vt = 50 N.
  const ContactPoint<double> c{{0, 0, 1}, 1e-4, {1.0, 0, -0.1}};
  const auto k = coefficients(300, 50);
  constexpr LawPolicy lammps_cap{NormalForce::compressive, FrictionCap::damped_total,
                                 SpringFrame::every_step};
  Vec3d spec_spring{}, lammps_spring{};
  ContactForce<double> spec{}, lammps{};
  for (int s = 0; s < 400; ++s) {  // the spring reaches either limit after ~25 steps
    spec = linear_contact(c, k, spec_spring, 1e-5);
    lammps = linear_contact<lammps_cap>(c, k, lammps_spring, 1e-5);
  }
  EXPECT_NEAR(spec.shear.x, 0.5 * 100.0, 1e-9);  // mu kn g on the spring, no dashpot
  EXPECT_NEAR(spec_spring.x, 50.0, 1e-9);
  EXPECT_NEAR(lammps.shear.x, 0.5 * 130.0, 1e-9);   // mu |Fn| on spring + dashpot
  EXPECT_NEAR(lammps_spring.x, 65.0 - 50.0, 1e-9);  // what the cap leaves after the dashpot
  EXPECT_NEAR(-lammps.force.z, 130.0, 1e-9);
}

TEST(LawPolicy, AboveRoundOffLeavesANearlyTangentialSpringAsItIs) {
  const ContactPoint<double> c{{0, 0, 1}, 1e-3, {0, 0, 0}};  // limit mu kn g = 500 N
  constexpr LawPolicy lammps_frame{NormalForce::compressive, FrictionCap::elastic_spring,
                                   SpringFrame::above_round_off};
  Vec3d spec{10, 0, 1e-12}, lammps = spec;  // |s . n| = 1e-12 < 1e-10 x 500 N
  linear_contact(c, coefficients(0, 0), spec, 1e-5);
  linear_contact<lammps_frame>(c, coefficients(0, 0), lammps, 1e-5);
  EXPECT_EQ(spec.z, 0.0);
  EXPECT_EQ(lammps.z, 1e-12);
  EXPECT_EQ(lammps.x, 10.0);
  Vec3d turned{10, 0, 1e-3};  // well above round-off: turned as the spec turns it
  linear_contact<lammps_frame>(c, coefficients(0, 0), turned, 1e-5);
  EXPECT_EQ(turned.z, 0.0);
  EXPECT_NEAR(turned.x, std::sqrt(100.0 + 1e-6), 1e-12);
}

// LAMMPS's pair granular for one contact, transcribed in its own variables. i is "self", j the
// partner: n_L = (x_i - x_j)/r = -normal, v_r = v_i - v_j = -relative_velocity.
struct LammpsContact {
  double kn, kt, mu, damp_n, damp_t;  // damp: the dashpot coefficients, N s/m
  Vec3d history{};                    // tangential displacement, m

  Vec3d force_on_i(const Vec3d& n, double delta, const Vec3d& vr, double dt) {
    if (delta <= 0.0) {  // not touching: the history is dropped
      history = {};
      return {};
    }
    const double vnnr = dot(vr, n);
    const Vec3d vtr = vr - vnnr * n;
    const double Fntot = kn * delta - damp_n * vnnr;  // no limit_damping
    const double Fscrit = mu * std::fabs(Fntot);
    const double rsht = dot(history, n);
    if (std::fabs(rsht) * kt > 1e-10 * Fscrit) {  // frame update
      const double shrmag = std::sqrt(norm2(history));
      history = history - rsht * n;
      const double prjmag = std::sqrt(norm2(history));
      history = (prjmag > 0 ? shrmag / prjmag : 0.0) * history;
    }
    history = history + dt * vtr;
    Vec3d fs = -kt * history - damp_t * vtr;
    const double magfs = std::sqrt(norm2(fs));
    if (magfs > Fscrit) {
      if (norm2(history) != 0.0) {
        history = (-1.0 / kt) * ((Fscrit / magfs) * fs + damp_t * vtr);
        fs = (Fscrit / magfs) * fs;
      } else {
        fs = {};
      }
    }
    return Fntot * n + fs;
  }
};

// A contact that loads, slides, turns, reverses, unloads until the dashpot pulls, and opens.
std::vector<ContactPoint<double>> scripted_contact() {
  std::vector<ContactPoint<double>> path;
  for (int s = 0; s < 3000; ++s) {
    const double t = s * 1e-5, a = 0.4 * std::sin(60.0 * t);  // the normal turns to and fro
    const Vec3d normal{std::sin(a), 0.3 * std::sin(a) * std::cos(a), std::cos(a)};
    const Vec3d unit = (1.0 / std::sqrt(norm2(normal))) * normal;
    const double overlap = 2e-4 * std::sin(M_PI * t / 0.028);  // opens after 28 ms
    const Vec3d v{0.8 * std::cos(150.0 * t), 0.3, -0.5 * std::cos(M_PI * t / 0.028)};
    path.push_back({unit, overlap, v});
  }
  return path;
}

TEST(LawPolicy, LammpsLawMatchesATranscriptionOfLammpsGranularStepByStep) {
  const auto k = coefficients(120, 38);
  LammpsContact reference{k.normal_stiffness, k.shear_stiffness, k.friction, k.normal_damping,
                          k.shear_damping};
  Vec3d lammps_spring{}, spec_spring{};
  double worst = 0, spec_worst = 0, scale = 0;
  int slipping = 0, tensile = 0;
  for (const ContactPoint<double>& c : scripted_contact()) {
    const Vec3d want =
        reference.force_on_i(-1.0 * c.normal, c.overlap, -1.0 * c.relative_velocity, 1e-5);
    const ContactForce<double> got = linear_contact<kLammpsLaw>(c, k, lammps_spring, 1e-5);
    const ContactForce<double> spec = linear_contact(c, k, spec_spring, 1e-5);
    scale = std::max(scale, std::sqrt(norm2(want)));
    worst = std::max(worst, std::sqrt(norm2(got.force - want)));
    spec_worst = std::max(spec_worst, std::sqrt(norm2(spec.force - want)));
    const double fn = dot(want, -1.0 * c.normal);
    tensile += c.overlap > 0 && fn < 0;
    slipping += c.overlap > 0 && std::sqrt(norm2(want - fn * (-1.0 * c.normal))) >=
                                     (1 - 1e-12) * k.friction * std::fabs(fn);
    // LAMMPS's history is the spring over -kt
    if (c.overlap > 0) {
      EXPECT_NEAR(lammps_spring.x, -k.shear_stiffness * reference.history.x, 1e-9 * scale);
    }
  }
  ASSERT_GT(scale, 100.0);
  EXPECT_GT(slipping, 300);  // the script reaches every branch
  EXPECT_GT(tensile, 10);
  EXPECT_LT(worst, 1e-10 * scale);
  EXPECT_GT(spec_worst, 1e-3 * scale);  // the spec's law is measurably another (negative control)
}

}  // namespace
}  // namespace dem
