#include "support.hpp"

#include <algorithm>
#include <cmath>
#include <random>

namespace dem::test {

SimulationConfig pile_config(int threads) {
  SimulationConfig c;
  c.domain = {{0, 0, 0}, {0.3, 0.3, 0.6}};
  c.time_step = 5e-5;
  c.skin = 0.004;
  c.threads = threads;
  c.particle_block = 128;
  c.materials = 2;
  c.max_overlap_fraction = 4.0;
  return c;
}

void pour_pile(Simulation& sim) {
  sim.add_box_walls(sim.config().domain, true);
  for (const auto& s : lattice_spheres(600, sim.config().domain, 0.01, 0.02, 5)) sim.add_sphere(s);
  sim.set_local_damping(0.3);
  sim.step(5000);
}

std::vector<SphereSpec> lattice_spheres(std::size_t n, const Box& box, double rmin, double rmax,
                                        std::uint32_t seed, double density) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> radius(rmin, rmax), jitter(-0.1 * rmax, 0.1 * rmax);
  const double pitch = 2.0 * rmax * 1.25;
  const Vec3d e = box.extent();
  const int nx = std::max(1, int((e.x - 2 * rmax) / pitch)),
            ny = std::max(1, int((e.y - 2 * rmax) / pitch));
  std::vector<SphereSpec> out;
  for (std::size_t k = 0; k < n; ++k) {
    const int ix = int(k % std::size_t(nx)), iy = int((k / std::size_t(nx)) % std::size_t(ny));
    const int iz = int(k / std::size_t(nx * ny));
    SphereSpec s;
    s.radius = radius(rng);
    s.density = density;
    s.position = {box.lower.x + 1.2 * rmax + ix * pitch + jitter(rng),
                  box.lower.y + 1.2 * rmax + iy * pitch + jitter(rng),
                  box.lower.z + 1.2 * rmax + iz * pitch + jitter(rng)};
    out.push_back(s);
  }
  return out;
}

std::vector<double> state_by_id(const Simulation& sim) {
  const ParticleStore& s = sim.particles();
  std::vector<double> out(s.size() * 15);
  for (std::size_t i = 0; i < s.size(); ++i) {
    double* o = &out[std::size_t(s.id[i]) * 15];
    const double v[15] = {s.x[i],  s.y[i],  s.z[i],  s.vx[i], s.vy[i], s.vz[i], s.wx[i], s.wy[i],
                          s.wz[i], s.fx[i], s.fy[i], s.fz[i], s.tx[i], s.ty[i], s.tz[i]};
    std::copy(v, v + 15, o);
  }
  return out;
}

void rebuild_reversed(Simulation& sim) {
  const auto& id = sim.particles().id;
  sim.rebuild_in_order(std::vector<ParticleId>(id.rbegin(), id.rend()));
}

}  // namespace dem::test
