#include "walls.hpp"

#include <algorithm>
#include <array>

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
    if (shear_x[e] != 0.0 || shear_y[e] != 0.0 || shear_z[e] != 0.0 || roll_x[e] != 0.0 ||
        roll_y[e] != 0.0 || roll_z[e] != 0.0)
      out.push_back({new_of_old.empty() ? particle[e] : new_of_old[particle[e]],
                     wall[e],
                     {shear_x[e], shear_y[e], shear_z[e]},
                     {roll_x[e], roll_y[e], roll_z[e]}});
  std::sort(out.begin(), out.end(), [](const WallShear& a, const WallShear& b) {
    return a.particle != b.particle ? a.particle < b.particle : a.wall < b.wall;
  });
  return out;
}

void WallContacts::build(const ListedCentres& at, std::size_t n, const std::vector<Plane>& planes,
                         double skin, const std::vector<WallShear>& history, std::size_t block) {
  std::vector<std::vector<Entry>> local(block_count(n, block));
  for_blocks(n, block, [&](std::size_t b, std::size_t p0, std::size_t p1) {
    for (std::size_t p = p0; p < p1; ++p) list_particle(at, p, planes, skin, local[b]);
  });
  assign(local, history);
}

void WallContacts::refresh(const ListedCentres& at, std::size_t n, const std::uint8_t* moved,
                           const std::vector<Plane>& planes, double skin, std::size_t block) {
  // Nothing to do unless a moved particle had an entry or gets one (the usual case: the grains
  // that move are away from the walls).
  std::vector<std::uint8_t> touched(block_count(n, block), 0);
  for_blocks(n, block, [&](std::size_t b, std::size_t p0, std::size_t p1) {
    std::size_t e = first_entry_of(std::uint32_t(p0));
    std::vector<Entry> scratch;
    for (std::size_t p = p0; p < p1 && touched[b] == 0; ++p) {
      if (moved[p] == 0) continue;
      while (e < size() && particle[e] < p) ++e;
      list_particle(at, p, planes, skin, scratch);
      touched[b] = (e < size() && particle[e] == p) || !scratch.empty();
    }
  });
  if (std::find(touched.begin(), touched.end(), 1) == touched.end()) return;
  const std::vector<WallShear> history = carry_history({});
  std::vector<std::vector<Entry>> local(block_count(n, block));
  for_blocks(n, block, [&](std::size_t b, std::size_t p0, std::size_t p1) {
    std::size_t e = first_entry_of(std::uint32_t(p0));
    for (std::size_t p = p0; p < p1; ++p) {
      if (moved[p] != 0) {
        list_particle(at, p, planes, skin, local[b]);
        continue;
      }
      while (e < size() && particle[e] < p) ++e;
      for (; e < size() && particle[e] == p; ++e) local[b].push_back({particle[e], wall[e]});
    }
  });
  assign(local, history);
}

void WallContacts::list_particle(const ListedCentres& at, std::size_t p,
                                 const std::vector<Plane>& planes, double skin,
                                 std::vector<Entry>& out) {
  for (std::size_t w = 0; w < planes.size(); ++w) {
    double gap;
    planes[w].seen_from(at.position(p), gap);
    if (gap < at.radius[p] + skin) out.push_back({std::uint32_t(p), std::uint16_t(w)});
  }
}

void WallContacts::assign(const std::vector<std::vector<Entry>>& local,
                          const std::vector<WallShear>& history) {
  std::size_t total = 0;
  for (auto& l : local) total += l.size();
  particle.resize(total), wall.resize(total);
  for (auto* a : {&shear_x, &shear_y, &shear_z, &force_x, &force_y, &force_z, &torque_x, &torque_y,
                  &torque_z, &dissipated, &roll_x, &roll_y, &roll_z})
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
      roll_x[e] = history[h].rolling.x, roll_y[e] = history[h].rolling.y,
      roll_z[e] = history[h].rolling.z;
    }
  }
}

void WallContacts::drop_rolling() {
  for (auto* a : {&roll_x, &roll_y, &roll_z}) std::fill(a->begin(), a->end(), 0.0);
}

WallEntries WallContacts::entries() {
  return {size(),          particle.data(), wall.data(),       shear_x.data(), shear_y.data(),
          shear_z.data(),  force_x.data(),  force_y.data(),    force_z.data(), torque_x.data(),
          torque_y.data(), torque_z.data(), dissipated.data(), roll_x.data(),  roll_y.data(),
          roll_z.data()};
}

DeepestOverlap WallContacts::compute(const SphereArrays& s, const std::vector<Plane>& planes,
                                     const ParamTable& t, double dt, std::size_t begin,
                                     std::size_t end) {
  return wall_forces(s, entries(), {planes.data(), planes.size()}, t, dt, begin, end);
}

DeepestOverlap WallContacts::compute_scalar(const SphereArrays& s, const std::vector<Plane>& planes,
                                            const ParamTable& t, double dt, std::size_t begin,
                                            std::size_t end) {
  return wall_forces_scalar(s, entries(), {planes.data(), planes.size()}, t, dt, begin, end);
}

void WallContacts::subtract_reactions(std::size_t begin, std::size_t end, Vec3d* per_wall) const {
  for (std::size_t e = begin; e < end; ++e)
    per_wall[wall[e]] -= Vec3d{force_x[e], force_y[e], force_z[e]};
}

std::size_t WallContacts::first_entry_of(std::uint32_t p) const {
  return std::size_t(std::lower_bound(particle.begin(), particle.end(), p) - particle.begin());
}

}  // namespace dem
