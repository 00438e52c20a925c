#include "large_bodies.hpp"

#include <algorithm>
#include <numeric>

#include "kernels/body_kernels.hpp"

namespace dem {

std::vector<BodyShear> BodyContacts::carry_history(const std::vector<std::uint32_t>& new_of_old,
                                                   const std::vector<LargeBody>& bodies) const {
  std::vector<BodyShear> out;
  for (std::size_t e = 0; e < size(); ++e)
    if (shear_x[e] != 0.0 || shear_y[e] != 0.0 || shear_z[e] != 0.0 || roll_x[e] != 0.0 ||
        roll_y[e] != 0.0 || roll_z[e] != 0.0)
      out.push_back({new_of_old.empty() ? sand[e] : new_of_old[sand[e]],
                     bodies[body[e]].id,
                     {shear_x[e], shear_y[e], shear_z[e]},
                     {roll_x[e], roll_y[e], roll_z[e]}});
  std::sort(out.begin(), out.end(), [](const BodyShear& a, const BodyShear& b) {
    return a.sand != b.sand ? a.sand < b.sand : a.body < b.body;
  });
  return out;
}

void BodyContacts::build(const CellGrid& grid, const ParticleStore& s, double max_sand_radius,
                         double binned_drift, const std::vector<LargeBody>& bodies, double skin,
                         const std::vector<BodyShear>& history) {
  std::vector<std::pair<std::uint32_t, std::uint32_t>> entries;
  const auto& order = grid.order();
  for (std::size_t b = 0; b < bodies.size(); ++b) {
    const LargeBody& body_b = bodies[b];
    const double reach = body_b.radius + max_sand_radius + skin + binned_drift;
    const auto lo = grid.coords(body_b.position.x - reach, body_b.position.y - reach,
                                body_b.position.z - reach);
    const auto hi = grid.coords(body_b.position.x + reach, body_b.position.y + reach,
                                body_b.position.z + reach);
    for (int cz = lo[2]; cz <= hi[2]; ++cz)
      for (int cy = lo[1]; cy <= hi[1]; ++cy)
        for (int cx = lo[0]; cx <= hi[0]; ++cx) {
          const std::uint32_t r = grid.rank(cx, cy, cz);
          for (std::uint32_t m = grid.begin(r); m < grid.end(r); ++m) {
            const std::uint32_t q = order[m];
            const double cut = body_b.radius + s.radius[q] + skin;
            if (norm2(s.position(q) - body_b.position) < cut * cut)
              entries.push_back({q, std::uint32_t(b)});
          }
        }
  }
  std::sort(entries.begin(), entries.end());
  const std::size_t n = entries.size();
  sand.resize(n), body.resize(n), touching.assign(n, 0), normal_magnitude.assign(n, 0.0);
  for (auto* a : {&shear_x, &shear_y, &shear_z, &force_x, &force_y, &force_z, &torque_x, &torque_y,
                  &torque_z, &body_torque_x, &body_torque_y, &body_torque_z, &dissipated, &roll_x,
                  &roll_y, &roll_z})
    a->assign(n, 0.0);
  std::size_t h = 0;  // (sand, body id) order is (sand, body index) order: one merge
  for (std::size_t e = 0; e < n; ++e) {
    sand[e] = entries[e].first, body[e] = entries[e].second;
    const BodyId id = bodies[body[e]].id;
    while (h < history.size() &&
           (history[h].sand < sand[e] || (history[h].sand == sand[e] && history[h].body < id)))
      ++h;
    if (h < history.size() && history[h].sand == sand[e] && history[h].body == id) {
      shear_x[e] = history[h].shear.x, shear_y[e] = history[h].shear.y,
      shear_z[e] = history[h].shear.z;
      roll_x[e] = history[h].rolling.x, roll_y[e] = history[h].rolling.y,
      roll_z[e] = history[h].rolling.z;
    }
  }
}

DeepestOverlap BodyContacts::compute(const SphereArrays& s, const std::vector<LargeBody>& bodies,
                                     const ParamTable& t, double dt) {
  kinematics_.clear();  // (kept: no allocation per step)
  for (const LargeBody& b : bodies)
    kinematics_.push_back({b.position, b.velocity, b.spin, b.radius, b.inv_mass(), b.material,
                           b.facet_stiffness, b.id});
  const BodyEntries e{size(),
                      sand.data(),
                      body.data(),
                      shear_x.data(),
                      shear_y.data(),
                      shear_z.data(),
                      force_x.data(),
                      force_y.data(),
                      force_z.data(),
                      torque_x.data(),
                      torque_y.data(),
                      torque_z.data(),
                      body_torque_x.data(),
                      body_torque_y.data(),
                      body_torque_z.data(),
                      touching.data(),
                      normal_magnitude.data(),
                      dissipated.data(),
                      roll_x.data(),
                      roll_y.data(),
                      roll_z.data()};
  return body_forces(s, e, kinematics_.data(), t, dt);
}

void BodyContacts::add_reactions(std::vector<LargeBody>& bodies) const {
  for (std::size_t e = 0; e < size(); ++e) {
    LargeBody& lb = bodies[body[e]];
    const Vec3d on_body = -Vec3d{force_x[e], force_y[e], force_z[e]};
    lb.sand_force += on_body;
    lb.sand_normal_sum += normal_magnitude[e];
    lb.contact_torque += Vec3d{body_torque_x[e], body_torque_y[e], body_torque_z[e]};
    lb.sand_contacts += touching[e];
  }
}

void BodyContacts::remove_body(std::uint32_t index) {
  std::size_t kept = 0;
  for (std::size_t e = 0; e < size(); ++e) {
    if (body[e] == index) continue;
    sand[kept] = sand[e], body[kept] = body[e] > index ? body[e] - 1 : body[e];
    touching[kept] = touching[e], normal_magnitude[kept] = normal_magnitude[e];
    for (auto* a :
         {&shear_x, &shear_y, &shear_z, &force_x, &force_y, &force_z, &torque_x, &torque_y,
          &torque_z, &body_torque_x, &body_torque_y, &body_torque_z, &dissipated, &roll_x,
                  &roll_y, &roll_z})
      (*a)[kept] = (*a)[e];
    ++kept;
  }
  sand.resize(kept), body.resize(kept), touching.resize(kept), normal_magnitude.resize(kept);
  for (auto* a : {&shear_x, &shear_y, &shear_z, &force_x, &force_y, &force_z, &torque_x, &torque_y,
                  &torque_z, &body_torque_x, &body_torque_y, &body_torque_z, &dissipated, &roll_x,
                  &roll_y, &roll_z})
    a->resize(kept);
}

std::size_t BodyContacts::first_entry_of(std::uint32_t p) const {
  return std::size_t(std::lower_bound(sand.begin(), sand.end(), p) - sand.begin());
}

}  // namespace dem
