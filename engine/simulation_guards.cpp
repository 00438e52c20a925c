// The run's checks: the time-step estimate against the step, and after every step the
// instability guard (non-finite states, grains out of the domain, contacts too deep).
#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>

#include "simulation.hpp"

namespace dem {

double Simulation::critical_time_step() const {
  double best = INFINITY;
  for (std::size_t i = 0; i < store_.size(); ++i)
    best = std::min(
        best, dem::critical_time_step(
                  store_.mass(i), stiffest_contact(table_, store_.material[i], store_.radius[i])));
  for (const auto& b : bodies_) {
    if (b.kinematic) continue;
    if (!b.is_clump()) {
      best = std::min(
          best, dem::critical_time_step(b.mass, stiffest_contact(table_, b.material, b.radius)));
      continue;
    }
    // a clump's pebble at arm d moves the mass 1 / (1/m + d^2/I) (its least moment I)
    for (const Pebble& p : b.pebbles) {
      const double mass = 1.0 / (1.0 / b.mass + norm2(p.offset) / b.inertia);
      best = std::min(
          best, dem::critical_time_step(mass, stiffest_contact(table_, b.material, p.radius)));
    }
  }
  return best;
}

void Simulation::check_time_step() const {
  const double crit = critical_time_step();
  const double allowed = config_.time_step_safety * crit;
  if (config_.time_step > allowed && !config_.allow_unstable_time_step) {
    std::ostringstream m;
    m << "time step " << config_.time_step
      << " s is above the stability limit: the critical estimate is " << crit
      << " s (sqrt(m/k) of the lightest, stiffest contact) and the safety factor "
      << config_.time_step_safety << " allows at most " << allowed
      << " s; lower the time step, soften the contacts, or force it (allow_unstable_time_step)";
    throw Error(m.str());
  }
}

void Simulation::check_finite() const {
  // The gather of every block records its first particle with a non-finite position, velocity
  // or spin; the first of the blocks (in index order) is reported.
  for (const std::size_t i : block_first_bad_) {
    if (i != kNone) {
      std::ostringstream m;
      m << "unstable: at step " << steps_ << " (t = " << time_ << " s) particle id " << store_.id[i]
        << " has a non-finite position or velocity; likely cause: the time step is too large for "
           "the "
           "contact stiffness (critical estimate "
        << critical_time_step() << " s, step " << config_.time_step
        << " s) or particles were created overlapping";
      throw Error(m.str());
    }
  }
  const auto cause = [&] {
    std::ostringstream m;
    m << "; likely cause: the time step is too large for the contact stiffness (critical estimate "
      << critical_time_step() << " s, step " << config_.time_step
      << " s), a contact too soft for the load, or particles created overlapping";
    return m.str();
  };
  for (const std::size_t i : block_first_out_) {
    if (i != kNone) {
      std::ostringstream m;
      m << "unstable: at step " << steps_ << " (t = " << time_ << " s) particle id " << store_.id[i]
        << " left the domain through its floor or sides at (" << store_.x[i] << ", " << store_.y[i]
        << ", " << store_.z[i] << ")" << cause();
      throw Error(m.str());
    }
  }
  const auto too_deep = [&](std::size_t i, double ratio, const std::string& partner) {
    std::ostringstream m;
    m << "unstable: at step " << steps_ << " (t = " << time_ << " s) particle id " << store_.id[i]
      << " overlaps " << partner << " by " << ratio << " of its radius (limit "
      << config_.max_overlap_fraction << ")" << cause()
      << "; if contacts this deep are expected, raise the guard (run.max_overlap in a case "
         "file, SimulationConfig::max_overlap_fraction)";
    throw Error(m.str());
  };
  for (const auto& [ratio, i] : block_max_overlap_)
    if (i != kNone && ratio > config_.max_overlap_fraction) too_deep(i, ratio, "a neighbour");
  for (const DeepestOverlap& d : block_deepest_wall_)
    if (d.particle != ~0u && d.ratio > config_.max_overlap_fraction)
      too_deep(d.particle, d.ratio, "wall " + std::to_string(d.partner));
  if (deepest_body_.particle != ~0u && deepest_body_.ratio > config_.max_overlap_fraction)
    too_deep(deepest_body_.particle, deepest_body_.ratio,
             "large body " + std::to_string(deepest_body_.partner));
  const auto sum = [](const Vec3d& v) { return v.x + v.y + v.z; };
  for (const auto& b : bodies_)
    if (!std::isfinite(sum(b.position) + sum(b.velocity) + sum(b.spin) + sum(b.force) +
                       sum(b.torque)))
      throw Error("unstable: at step " + std::to_string(steps_) + " large body " +
                  std::to_string(b.id) +
                  " has a non-finite position, velocity, force or torque (time step or stiffness)");
}

OverlapDepths Simulation::overlap_depths() const {
  OverlapDepths d;
  for (const auto& [ratio, i] : block_max_overlap_)
    if (i != kNone) d.sand_sand = std::max(d.sand_sand, ratio);
  for (const DeepestOverlap& w : block_deepest_wall_) d.sand_wall = std::max(d.sand_wall, w.ratio);
  d.sand_body = deepest_body_.ratio;
  return d;
}

}  // namespace dem
