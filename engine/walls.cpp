#include "walls.hpp"

#include <algorithm>

#include "kernels/kinematics.hpp"
#include "parallel.hpp"

namespace dem {

std::vector<Plane> box_walls(const Box& box, bool open_top, int material) {
  std::vector<Plane> w{{box.lower, {0, 0, 1}, material},
                       {box.lower, {1, 0, 0}, material},
                       {box.upper, {-1, 0, 0}, material},
                       {box.lower, {0, 1, 0}, material},
                       {box.upper, {0, -1, 0}, material}};
  if (!open_top) w.push_back({box.upper, {0, 0, -1}, material});
  return w;
}

std::vector<WallShear> WallContacts::carry_history(
    const std::vector<std::uint32_t>& new_of_old) const {
  std::vector<WallShear> out;
  for (std::size_t e = 0; e < size(); ++e)
    if (shear_x[e] != 0.0 || shear_y[e] != 0.0 || shear_z[e] != 0.0)
      out.push_back({new_of_old.empty() ? particle[e] : new_of_old[particle[e]],
                     wall[e],
                     {shear_x[e], shear_y[e], shear_z[e]}});
  std::sort(out.begin(), out.end(), [](const WallShear& a, const WallShear& b) {
    return a.particle != b.particle ? a.particle < b.particle : a.wall < b.wall;
  });
  return out;
}

void WallContacts::build(const ParticleStore& s, const std::vector<Plane>& planes, double skin,
                         const std::vector<WallShear>& history, std::size_t block) {
  const std::size_t n = s.size(), nb = block_count(n, block);
  std::vector<std::vector<std::pair<std::uint32_t, std::uint16_t>>> local(nb);
  for_blocks(n, block, [&](std::size_t b, std::size_t p0, std::size_t p1) {
    for (std::size_t p = p0; p < p1; ++p)
      for (std::size_t w = 0; w < planes.size(); ++w) {
        double gap;
        planes[w].seen_from(s.position(p), gap);
        if (gap < s.radius[p] + skin) local[b].push_back({std::uint32_t(p), std::uint16_t(w)});
      }
  });
  std::size_t total = 0;
  for (auto& l : local) total += l.size();
  particle.resize(total), wall.resize(total);
  for (auto* a : {&shear_x, &shear_y, &shear_z, &force_x, &force_y, &force_z, &torque_x, &torque_y,
                  &torque_z})
    a->assign(total, 0.0);
  std::size_t e = 0;
  for (auto& l : local)
    for (auto [p, w] : l) particle[e] = p, wall[e] = w, ++e;
  // history: both lists are sorted by (particle, wall): merge
  std::size_t h = 0;
  for (e = 0; e < total && h < history.size(); ++e) {
    while (h < history.size() &&
           (history[h].particle < particle[e] ||
            (history[h].particle == particle[e] && history[h].wall < wall[e])))
      ++h;
    if (h < history.size() && history[h].particle == particle[e] && history[h].wall == wall[e]) {
      shear_x[e] = history[h].shear.x, shear_y[e] = history[h].shear.y,
      shear_z[e] = history[h].shear.z;
    }
  }
}

void WallContacts::compute(const SphereArrays& s, const std::vector<Plane>& planes,
                           const ParamTable& t, double dt, std::size_t begin, std::size_t end) {
  for (std::size_t e = begin; e < end; ++e) {
    const std::uint32_t p = particle[e];
    const Plane& w = planes[wall[e]];
    const SphereState<double> a{{s.x[p], s.y[p], s.z[p]},
                                {s.vx[p], s.vy[p], s.vz[p]},
                                {s.wx[p], s.wy[p], s.wz[p]},
                                s.radius[p],
                                s.inv_mass[p]};
    const ParamsOf<double> q = params_of(t.pairs[s.material[p] * t.materials + w.material]);
    Vec3d shear{shear_x[e], shear_y[e], shear_z[e]};
    double gap;
    const Plane seen = w.seen_from(a.position, gap);  // a disc: its face or its rim
    const PairOutput<double> out =
        sphere_plane_contact(a, seen.point, seen.normal, q, shear, dt, w.velocity);
    shear_x[e] = shear.x, shear_y[e] = shear.y, shear_z[e] = shear.z;
    force_x[e] = out.force.x, force_y[e] = out.force.y, force_z[e] = out.force.z;
    const double arm = s.radius[p] - out.half_overlap;
    torque_x[e] = arm * out.moment.x, torque_y[e] = arm * out.moment.y,
    torque_z[e] = arm * out.moment.z;
  }
}

void WallContacts::subtract_reactions(std::size_t begin, std::size_t end, Vec3d* per_wall) const {
  for (std::size_t e = begin; e < end; ++e)
    per_wall[wall[e]] -= Vec3d{force_x[e], force_y[e], force_z[e]};
}

std::size_t WallContacts::first_entry_of(std::uint32_t p) const {
  return std::size_t(std::lower_bound(particle.begin(), particle.end(), p) - particle.begin());
}

}  // namespace dem
