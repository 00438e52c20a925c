#include "bed.hpp"

#include <algorithm>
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

std::vector<SphereSpec> random_loose_bed(const BedSpec& spec, double height, double scale) {
  const std::vector<double> radii = seeded_radii(spec);
  const Vec3d lo = spec.box.lower;
  const Vec3d hi{spec.box.upper.x, spec.box.upper.y, spec.box.lower.z + height};
  const double cell = 2.0 * spec.rmax * scale;  // a grain's overlaps are in its 27 cells
  const auto cells_along = [&](double extent) { return std::max(1, int(extent / cell)); };
  const int nx = cells_along(hi.x - lo.x), ny = cells_along(hi.y - lo.y),
            nz = cells_along(hi.z - lo.z);
  const auto index = [&](const Vec3d& p, int& i, int& j, int& k) {
    i = std::min(nx - 1, int((p.x - lo.x) / (hi.x - lo.x) * nx));
    j = std::min(ny - 1, int((p.y - lo.y) / (hi.y - lo.y) * ny));
    k = std::min(nz - 1, int((p.z - lo.z) / (hi.z - lo.z) * nz));
  };
  std::vector<std::vector<std::uint32_t>> members(std::size_t(nx) * ny * nz);
  std::vector<SphereSpec> out;
  out.reserve(radii.size());
  std::mt19937_64 rng(spec.seed ^ 0x5eed5eedull);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  constexpr int kAttempts = 100000;
  for (const double radius : radii) {
    const double r = radius * scale;
    int attempt = 0;
    for (; attempt < kAttempts; ++attempt) {
      const Vec3d p{lo.x + r + u(rng) * (hi.x - lo.x - 2 * r),
                    lo.y + r + u(rng) * (hi.y - lo.y - 2 * r),
                    lo.z + r + u(rng) * (hi.z - lo.z - 2 * r)};
      int ci, cj, ck;
      index(p, ci, cj, ck);
      bool free = true;
      for (int k = std::max(0, ck - 1); free && k <= std::min(nz - 1, ck + 1); ++k)
        for (int j = std::max(0, cj - 1); free && j <= std::min(ny - 1, cj + 1); ++j)
          for (int i = std::max(0, ci - 1); free && i <= std::min(nx - 1, ci + 1); ++i)
            for (const std::uint32_t q : members[(std::size_t(k) * ny + j) * nx + i]) {
              const double reach = r + out[q].radius;
              if (norm2(out[q].position - p) < reach * reach) {
                free = false;
                break;
              }
            }
      if (!free) continue;
      members[(std::size_t(ck) * ny + cj) * nx + ci].push_back(std::uint32_t(out.size()));
      SphereSpec s;
      s.position = p, s.radius = r, s.density = spec.density;
      out.push_back(s);
      break;
    }
    if (attempt == kAttempts)
      throw Error("bed: no room for grain " + std::to_string(out.size() + 1) + " of " +
                  std::to_string(radii.size()) + " at " + std::to_string(scale) +
                  " of its radius in a fill height of " + std::to_string(height) +
                  " m (lower initial_scale)");
  }
  return out;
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
