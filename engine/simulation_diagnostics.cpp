// Diagnostics of the state (not on the hot path): contacts, energies, the settling measure,
// the overlapping pairs for checks against brute force.
#include <algorithm>
#include <cmath>

#include "simulation.hpp"

namespace dem {

std::size_t Simulation::sand_contacts() const {
  return pairs_.contacts(store_);
}

double Simulation::coordination_number() const {
  return store_.size() == 0 ? 0.0 : 2.0 * double(sand_contacts()) / double(store_.size());
}

Energies Simulation::energies() const {
  Energies e;
  const ParticleStore& s = store_;
  const Vec3d g = config_.gravity;
  for (std::size_t i = 0; i < s.size(); ++i) {
    const double m = s.mass(i), I = 1.0 / s.inv_inertia[i];
    e.kinetic_sand += 0.5 * m * norm2(s.velocity(i)) + 0.5 * I * norm2(s.angular_velocity(i));
    e.gravitational -= m * dot(g, s.position(i));
  }
  for (const auto& b : bodies_) {
    const double turning =
        b.is_clump()  // 1/2 w . L, L = R I R^T w
            ? dot(b.spin, angular_momentum(b.orientation, b.principal_inertia, b.spin))
            : b.inertia * norm2(b.spin);
    e.kinetic_bodies += 0.5 * b.mass * norm2(b.velocity) + 0.5 * turning;
    if (!b.kinematic) e.gravitational -= b.mass * dot(g, b.position);
  }
  // kn g^2 / 2 + |Fs|^2 / 2 ks + |Mr|^2 / 2 kr (the rolling spring, kr = ks rbar^2)
  auto spring_energy = [](double kn, double ks, double overlap, const Vec3d& shear,
                          double rolling_rbar = 0.0, const Vec3d& rolling = {}) {
    if (overlap <= 0.0) return 0.0;
    const double kr = ks * rolling_rbar * rolling_rbar;
    return 0.5 * kn * overlap * overlap + (ks > 0.0 ? 0.5 * norm2(shear) / ks : 0.0) +
           (kr > 0.0 ? 0.5 * norm2(rolling) / kr : 0.0);
  };
  const bool rolls = pairs_.rolling();
  const auto pair_rolling = [&](std::size_t k) {
    return rolls ? Vec3d{pairs_.roll_x[k], pairs_.roll_y[k], pairs_.roll_z[k]} : Vec3d{};
  };
  pairs_.for_each_pair([&](std::size_t k) {
    const std::size_t i = pairs_.i[k], j = pairs_.j[k];
    const double ri = s.radius[i], rj = s.radius[j];
    const double g_ = ri + rj - std::sqrt(norm2(s.position(j) - s.position(i)));
    double kn, ks;
    pair_stiffness(table_(s.material[i], s.material[j]).stiffness, std::min(ri, rj), ri + rj, kn,
                   ks);
    e.elastic +=
        spring_energy(kn, ks, g_, {pairs_.shear_x[k], pairs_.shear_y[k], pairs_.shear_z[k]},
                      ri * rj / (ri + rj), pair_rolling(k));
  });
  for (std::size_t w = 0; w < wall_contacts_.size(); ++w) {
    const std::size_t i = wall_contacts_.particle[w];
    const Plane& pl = planes_[wall_contacts_.wall[w]];
    double gap;
    pl.seen_from(s.position(i), gap);
    const double r = s.radius[i], g_ = r - gap;
    double kn, ks;
    pair_stiffness(table_(s.material[i], pl.material).stiffness, r, r, kn, ks);
    e.elastic += spring_energy(
        kn, ks, g_,
        {wall_contacts_.shear_x[w], wall_contacts_.shear_y[w], wall_contacts_.shear_z[w]}, r,
        {wall_contacts_.roll_x[w], wall_contacts_.roll_y[w], wall_contacts_.roll_z[w]});
  }
  for (std::size_t q = 0; q < body_contacts_.size(); ++q) {
    const std::size_t i = body_contacts_.sand[q];
    const LargeBody& lb = bodies_[body_contacts_.body_of(q)];
    const BodySphere b = lb.sphere(body_contacts_.pebble_of(q));
    const double r = s.radius[i], g_ = r + b.radius - std::sqrt(norm2(b.position - s.position(i)));
    double kn, ks;
    const bool facet = lb.facet_stiffness;  // the grain as against a wall: rbar = L = r
    pair_stiffness(table_(s.material[i], lb.material).stiffness, facet ? r : std::min(r, b.radius),
                   facet ? r : r + b.radius, kn, ks);
    e.elastic += spring_energy(
        kn, ks, g_,
        {body_contacts_.shear_x[q], body_contacts_.shear_y[q], body_contacts_.shear_z[q]},
        facet ? r : r * b.radius / (r + b.radius),
        {body_contacts_.roll_x[q], body_contacts_.roll_y[q], body_contacts_.roll_z[q]});
  }
  return e;
}

double Simulation::sand_kinetic_energy() const {
  const ParticleStore& s = store_;
  double e = 0.0;
  for (std::size_t i = 0; i < s.size(); ++i)
    e += 0.5 *
         (norm2(s.velocity(i)) / s.inv_mass[i] + norm2(s.angular_velocity(i)) / s.inv_inertia[i]);
  return e;
}

double Simulation::unbalanced_force_ratio() const {
  // |sum of the contact forces + m g| per grain, over m |g| per grain, both averaged: the
  // grains' contact sums of the last force evaluation (sand, walls and bodies in them).
  const ParticleStore& s = store_;
  if (s.size() == 0 || pairs_.sums.size() < kOutStride * s.size()) return 0.0;
  const Vec3d g = config_.gravity;
  double unbalanced = 0.0, weight = 0.0;
  for (std::size_t i = 0; i < s.size(); ++i) {
    const double* rec = pairs_.sum_record(i);
    const double m = 1.0 / s.inv_mass[i];
    unbalanced += std::sqrt(norm2(Vec3d{rec[0], rec[1], rec[2]} + m * g));
    weight += m * std::sqrt(norm2(g));
  }
  return weight > 0.0 ? unbalanced / weight : 0.0;
}

OverlapSet Simulation::overlaps() const {
  OverlapSet o;
  const ParticleStore& s = store_;
  pairs_.for_each_pair([&](std::size_t k) {
    const std::size_t i = pairs_.i[k], j = pairs_.j[k];
    const double reach = s.radius[i] + s.radius[j];
    if (norm2(s.position(j) - s.position(i)) < reach * reach)
      o.sand_sand.emplace_back(std::min(s.id[i], s.id[j]), std::max(s.id[i], s.id[j]));
  });
  for (std::size_t q = 0; q < body_contacts_.size(); ++q) {
    const std::size_t i = body_contacts_.sand[q];
    const LargeBody& lb = bodies_[body_contacts_.body_of(q)];
    const BodySphere b = lb.sphere(body_contacts_.pebble_of(q));
    const double reach = s.radius[i] + b.radius;
    if (norm2(b.position - s.position(i)) < reach * reach) o.sand_body.emplace_back(s.id[i], lb.id);
  }
  std::sort(o.sand_sand.begin(), o.sand_sand.end());
  std::sort(o.sand_body.begin(), o.sand_body.end());
  return o;
}

}  // namespace dem
