#include "bed.hpp"

#include <cmath>
#include <random>

#include "engine/errors.hpp"

namespace dem::cases {

std::vector<double> seeded_radii(const BedSpec& spec) {
  if (!(spec.rmin > 0 && spec.rmax >= spec.rmin))
    throw Error("bed: radii must satisfy 0 < rmin <= rmax (got " + std::to_string(spec.rmin) +
                ", " + std::to_string(spec.rmax) + ")");
  std::mt19937_64 rng(spec.seed);
  std::vector<double> r(spec.count);
  if (spec.distribution == RadiusDistribution::uniform || spec.rmax == spec.rmin) {
    std::uniform_real_distribution<double> u(spec.rmin, spec.rmax);
    for (auto& v : r) v = u(rng);
  } else {
    std::normal_distribution<double> g(0.5 * (spec.rmin + spec.rmax),
                                       (spec.rmax - spec.rmin) * spec.sigma_fraction);
    for (auto& v : r) {
      do v = g(rng);
      while (v < spec.rmin || v > spec.rmax);  // truncated: redraw outside the bounds
    }
  }
  return r;
}

double mean_sphere_volume(const BedSpec& spec) {
  const double a = spec.rmin, b = spec.rmax;
  if (spec.distribution == RadiusDistribution::uniform || b == a)
    return 4.0 / 3.0 * M_PI * (std::pow(b, 4) - std::pow(a, 4)) / (4.0 * std::max(b - a, 1e-300)) +
           (b == a ? 4.0 / 3.0 * M_PI * a * a * a : 0.0);
  const double mu = 0.5 * (a + b), sd = (b - a) * spec.sigma_fraction;
  const int n = 4000;  // midpoint rule on the truncated density
  double w = 0, m3 = 0;
  for (int k = 0; k < n; ++k) {
    const double r = a + (b - a) * (k + 0.5) / n, p = std::exp(-0.5 * std::pow((r - mu) / sd, 2));
    w += p, m3 += p * r * r * r;
  }
  return 4.0 / 3.0 * M_PI * m3 / w;
}

std::vector<SphereSpec> lattice_bed(const BedSpec& spec) {
  const std::vector<double> radii = seeded_radii(spec);
  const double nn = 2 * spec.rmax + 0.001, h = nn / std::sqrt(2.0);  // FCC: half cell edge
  const Vec3d lo =
      spec.box.lower + Vec3d{spec.rmax + 0.0005, spec.rmax + 0.0005, spec.rmax + 0.0005};
  const Vec3d hi = spec.box.upper - Vec3d{spec.rmax + 0.0005, spec.rmax + 0.0005, 0};
  const int nx = int((hi.x - lo.x) / h) + 1, ny = int((hi.y - lo.y) / h) + 1;
  std::vector<SphereSpec> out;
  out.reserve(spec.count);
  for (int k = 0; out.size() < spec.count; ++k)
    for (int j = 0; j < ny && out.size() < spec.count; ++j)
      for (int i = 0; i < nx && out.size() < spec.count; ++i) {
        if ((i + j + k) % 2) continue;
        SphereSpec s;
        s.position = {lo.x + i * h, lo.y + j * h, lo.z + k * h};
        s.radius = radii[out.size()];
        s.density = spec.density;
        out.push_back(s);
      }
  return out;
}

std::size_t add_sand_from_data(Simulation& sim, const DataFile& data, int sand_material) {
  std::size_t n = 0;
  for (const auto& d : data.spheres) {
    if (d.type != 1) continue;
    sim.add_sphere({d.position, d.velocity, d.spin, 0.5 * d.diameter, d.density, sand_material});
    ++n;
  }
  return n;
}

double settle(Simulation& sim, double max_time, double ke_per_particle, double damping,
              std::uint64_t chunk) {
  const double alpha = sim.config().local_damping;
  sim.set_local_damping(damping);
  const double t0 = sim.time();
  while (sim.time() - t0 < max_time) {
    sim.step(chunk);
    if (sim.energies().kinetic_sand < ke_per_particle * double(sim.particle_count())) break;
  }
  sim.set_local_damping(alpha);
  return sim.time() - t0;
}

}  // namespace dem::cases
