#include "large_bodies.hpp"

#include <algorithm>
#include <numeric>

#include "kernels/body_kernels.hpp"

namespace dem {

void LargeBody::resize_wall_shear(std::size_t planes) {
  const std::size_t spheres = sphere_count();
  const std::size_t before = spheres == 0 ? 0 : wall_shear.size() / spheres;
  std::vector<Vec3d> springs(spheres * planes);
  for (std::size_t k = 0; k < spheres; ++k)
    for (std::size_t w = 0; w < std::min(before, planes); ++w)
      springs[k * planes + w] = wall_shear[k * before + w];
  wall_shear.swap(springs);
}

void BodyContacts::index_spheres(const std::vector<LargeBody>& bodies) {
  sphere_body_.clear(), sphere_pebble_.clear(), first_sphere_.assign(1, 0);
  for (std::size_t b = 0; b < bodies.size(); ++b) {
    for (std::size_t k = 0; k < bodies[b].sphere_count(); ++k)
      sphere_body_.push_back(std::uint32_t(b)), sphere_pebble_.push_back(std::uint32_t(k));
    first_sphere_.push_back(std::uint32_t(sphere_body_.size()));
  }
  kinematics_.resize(sphere_body_.size());
  refresh_kinematics(bodies);
}

void BodyContacts::refresh_kinematics(const std::vector<LargeBody>& bodies) {
  for (std::size_t s = 0; s < kinematics_.size(); ++s) {
    const LargeBody& lb = bodies[sphere_body_[s]];
    const BodySphere ball = lb.sphere(sphere_pebble_[s]);
    kinematics_[s] = {ball.position, ball.velocity,      lb.spin, ball.radius, lb.inv_mass(),
                      lb.material,   lb.facet_stiffness, lb.id};
  }
}

std::vector<BodyShear> BodyContacts::carry_history(const std::vector<std::uint32_t>& new_of_old,
                                                   const std::vector<LargeBody>& bodies) const {
  std::vector<BodyShear> out;
  for (std::size_t e = 0; e < size(); ++e)
    if (shear_x[e] != 0.0 || shear_y[e] != 0.0 || shear_z[e] != 0.0 || roll_x[e] != 0.0 ||
        roll_y[e] != 0.0 || roll_z[e] != 0.0)
      out.push_back({new_of_old.empty() ? sand[e] : new_of_old[sand[e]],
                     bodies[sphere_body_[body[e]]].id,
                     sphere_pebble_[body[e]],
                     {shear_x[e], shear_y[e], shear_z[e]},
                     {roll_x[e], roll_y[e], roll_z[e]}});
  std::sort(out.begin(), out.end(), [](const BodyShear& a, const BodyShear& b) {
    return a.sand != b.sand ? a.sand < b.sand
                            : (a.body != b.body ? a.body < b.body : a.pebble < b.pebble);
  });
  return out;
}

void BodyContacts::build(const CellGrid& grid, const ParticleStore& s, double max_sand_radius,
                         double binned_drift, const std::vector<LargeBody>& bodies, double skin,
                         const std::vector<BodyShear>& history) {
  std::vector<std::pair<std::uint32_t, std::uint32_t>> entries;
  const auto& order = grid.order();
  index_spheres(bodies);
  for (std::size_t b = 0; b < kinematics_.size(); ++b) {  // each contact sphere
    const BodyKinematics& body_b = kinematics_[b];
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
  for (auto* a :
       {&shear_x, &shear_y, &shear_z, &force_x, &force_y, &force_z, &torque_x, &torque_y, &torque_z,
        &body_torque_x, &body_torque_y, &body_torque_z, &dissipated, &roll_x, &roll_y, &roll_z})
    a->assign(n, 0.0);
  std::size_t h = 0;  // (sand, body id, pebble) order is (sand, sphere) order: one merge
  const auto before = [](const BodyShear& a, std::uint32_t sand_e, BodyId id, std::uint32_t k) {
    return a.sand != sand_e ? a.sand < sand_e : (a.body != id ? a.body < id : a.pebble < k);
  };
  for (std::size_t e = 0; e < n; ++e) {
    sand[e] = entries[e].first, body[e] = entries[e].second;
    const BodyId id = bodies[sphere_body_[body[e]]].id;
    const std::uint32_t k = sphere_pebble_[body[e]];
    while (h < history.size() && before(history[h], sand[e], id, k)) ++h;
    if (h < history.size() && history[h].sand == sand[e] && history[h].body == id &&
        history[h].pebble == k) {
      shear_x[e] = history[h].shear.x, shear_y[e] = history[h].shear.y,
      shear_z[e] = history[h].shear.z;
      roll_x[e] = history[h].rolling.x, roll_y[e] = history[h].rolling.y,
      roll_z[e] = history[h].rolling.z;
    }
  }
}

DeepestOverlap BodyContacts::compute(const SphereArrays& s, const std::vector<LargeBody>& bodies,
                                     const ParamTable& t, double dt) {
  if (first_sphere_.size() != bodies.size() + 1)
    index_spheres(bodies);  // (not listed yet: indexes and takes the kinematics)
  else
    refresh_kinematics(bodies);  // (the spheres were indexed at the last build)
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

void BodyContacts::drop_rolling() {
  for (auto* a : {&roll_x, &roll_y, &roll_z}) std::fill(a->begin(), a->end(), 0.0);
}

void BodyContacts::add_reactions(std::vector<LargeBody>& bodies) const {
  for (std::size_t e = 0; e < size(); ++e) {
    LargeBody& lb = bodies[sphere_body_[body[e]]];
    const Vec3d on_body = -Vec3d{force_x[e], force_y[e], force_z[e]};
    lb.sand_force += on_body;
    lb.sand_normal_sum += normal_magnitude[e];
    lb.contact_torque += Vec3d{body_torque_x[e], body_torque_y[e], body_torque_z[e]};
    if (lb.is_clump())  // the pebble's force about the clump's centre of mass
      lb.contact_torque += cross(kinematics_[body[e]].position - lb.position, on_body);
    lb.sand_contacts += touching[e];
  }
}

void BodyContacts::remove_body(std::uint32_t index) {
  if (std::size_t(index) + 1 >= first_sphere_.size()) return;  // added since the last listing
  const std::uint32_t first = first_sphere_[index], count = first_sphere_[index + 1] - first;
  std::size_t kept = 0;
  for (std::size_t e = 0; e < size(); ++e) {
    if (sphere_body_[body[e]] == index) continue;
    sand[kept] = sand[e], body[kept] = body[e] >= first + count ? body[e] - count : body[e];
    touching[kept] = touching[e], normal_magnitude[kept] = normal_magnitude[e];
    for (auto* a : {&shear_x, &shear_y, &shear_z, &force_x, &force_y, &force_z, &torque_x,
                    &torque_y, &torque_z, &body_torque_x, &body_torque_y, &body_torque_z,
                    &dissipated, &roll_x, &roll_y, &roll_z})
      (*a)[kept] = (*a)[e];
    ++kept;
  }
  sand.resize(kept), body.resize(kept), touching.resize(kept), normal_magnitude.resize(kept);
  const auto from = std::ptrdiff_t(first), to = std::ptrdiff_t(first + count);
  kinematics_.erase(kinematics_.begin() + from, kinematics_.begin() + to);
  sphere_body_.erase(sphere_body_.begin() + from, sphere_body_.begin() + to);
  sphere_pebble_.erase(sphere_pebble_.begin() + from, sphere_pebble_.begin() + to);
  for (auto& b : sphere_body_) b -= b > index ? 1 : 0;
  first_sphere_.erase(first_sphere_.begin() + std::ptrdiff_t(index) + 1);
  for (std::size_t b = index + 1; b < first_sphere_.size(); ++b) first_sphere_[b] -= count;
  for (auto* a :
       {&shear_x, &shear_y, &shear_z, &force_x, &force_y, &force_z, &torque_x, &torque_y, &torque_z,
        &body_torque_x, &body_torque_y, &body_torque_z, &dissipated, &roll_x, &roll_y, &roll_z})
    a->resize(kept);
}

std::size_t BodyContacts::first_entry_of(std::uint32_t p) const {
  return std::size_t(std::lower_bound(sand.begin(), sand.end(), p) - sand.begin());
}

}  // namespace dem
