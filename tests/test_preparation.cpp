// Bed preparation by PFC's radius expansion (BedCase::method = "expansion"): the random loose
// start (no overlaps, in the box, seeded), and a small bed expanded in its closed box to the
// target porosity, then settled under gravity without the lid.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "cases/lib/bed.hpp"
#include "cases/lib/prepare.hpp"

namespace dem::cases {
namespace {

BedSpec small_spec() {
  BedSpec s;
  s.box = {{0, 0, 0}, {0.4, 0.4, 0.4}};
  s.rmin = 0.012, s.rmax = 0.018;
  s.count = 1500;
  s.seed = 11;
  return s;
}

TEST(Preparation, RandomLooseBedHasNoOverlapsAndStaysInTheBox) {
  const BedSpec spec = small_spec();
  const double height = 0.25, scale = 0.5;
  const auto a = random_loose_bed(spec, height, scale);
  ASSERT_EQ(a.size(), spec.count);
  const auto radii = seeded_radii(spec);
  for (std::size_t k = 0; k < a.size(); ++k) {
    const SphereSpec& s = a[k];
    ASSERT_DOUBLE_EQ(s.radius, radii[k] * scale);
    ASSERT_GE(s.position.x - s.radius, 0.0);
    ASSERT_LE(s.position.x + s.radius, 0.4);
    ASSERT_GE(s.position.y - s.radius, 0.0);
    ASSERT_LE(s.position.y + s.radius, 0.4);
    ASSERT_GE(s.position.z - s.radius, 0.0);
    ASSERT_LE(s.position.z + s.radius, height);
    for (std::size_t q = 0; q < k; ++q) {
      const double reach = s.radius + a[q].radius;
      ASSERT_GE(norm2(s.position - a[q].position), reach * reach) << k << " overlaps " << q;
    }
  }
  const auto b = random_loose_bed(spec, height, scale);  // seeded: the same again
  for (std::size_t k = 0; k < a.size(); ++k) ASSERT_EQ(norm2(a[k].position - b[k].position), 0.0);
  // no room: refused with the reason
  try {
    random_loose_bed(spec, 0.05, 1.0);
    FAIL() << "1,500 full-size grains fitted into a 5 cm layer";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("no room"), std::string::npos) << e.what();
  }
}

TEST(Preparation, RadiusExpansionFillsTheClosedBoxToTheTargetPorosityThenSettles) {
  BedCase bed;
  bed.name = "expansion-test";
  bed.spec = small_spec();
  bed.method = "expansion";
  bed.target_porosity = 0.40;
  bed.porosity_tolerance = 1.0;  // a bed this small is all wall effect: not checked here
  bed.initial_scale = 0.5;
  bed.expansion_stages = 5;
  bed.expansion_time = 0.25;
  bed.compaction_time = 0.5;
  bed.settle_time = 0.5;
  bed.settle_damping = 0.7;
  bed.ke_per_particle = 1e-6;
  bed.contact.damping = "none";
  const double area = 0.4 * 0.4;
  const double lid =
      double(bed.spec.count) * mean_sphere_volume(bed.spec) / ((1 - bed.target_porosity) * area);
  const auto dir = std::filesystem::temp_directory_path() / "dem-test-expansion";
  std::filesystem::remove_all(dir);
  const PreparedBed p = prepare_bed(bed, 2, (dir / "bed.ckpt").string(), nullptr);
  const Simulation sim(p.state, 1);
  double top = 0;
  std::size_t outside = 0;
  const auto radii = seeded_radii(bed.spec);
  double largest_error = 0;
  for (std::size_t i = 0; i < sim.particle_count(); ++i) {
    const ParticleStore& s = sim.particles();
    top = std::max(top, s.z[i] + s.radius[i]);
    outside += s.x[i] < 0 || s.x[i] > 0.4 || s.y[i] < 0 || s.y[i] > 0.4 || s.z[i] < 0;
    largest_error = std::max(largest_error, std::abs(s.radius[i] - radii[s.id[i]]));
  }
  std::printf(
      "lid at %.4f m; settled: surface %.4f m, highest grain top %.4f m, coordination "
      "%.2f, kinetic energy %.2e J per grain, %.2f s simulated\n",
      lid, p.report.surface_m, top, p.report.coordination,
      p.report.kinetic_energy / double(p.report.particles), p.report.simulated_s);
  EXPECT_EQ(p.report.particles, bed.spec.count);
  EXPECT_EQ(outside, 0u);
  EXPECT_LT(largest_error, 1e-15) << "every grain at its full seeded radius";
  // the packing filled the closed box and, without the lid, stays where it was (it does not
  // fall to the floor, nor burst out): the surface within two grain diameters of the lid
  EXPECT_NEAR(p.report.surface_m, lid, 4 * bed.spec.rmax);
  EXPECT_LT(top, lid + 4 * bed.spec.rmax);
  EXPECT_GT(p.report.coordination, 3.5) << "a packing in contact";
  EXPECT_LT(p.report.kinetic_energy / double(p.report.particles), 1e-5) << "at rest";
  EXPECT_EQ(sim.walls().size(), 5u) << "the lid is gone";
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace dem::cases
