// State capture and restore (checkpoints): Simulation::capture_state, the restoring
// constructor and the consistency checks of a restored state.
#include <algorithm>
#include <cmath>
#include <string>

#include "simulation.hpp"
#include "simulation_internal.hpp"

namespace dem {

SimulationState Simulation::capture_state() {
  ensure_ready();  // (only what the next step would do first: lists and forces of a new set-up)
  SimulationState st;
  st.config = config_;
  st.table = table_;
  st.store = store_;
  st.next_particle_id = next_id_;
  st.next_body_id = next_body_id_;
  st.planes = planes_;
  st.wall_reaction = wall_reaction_;
  st.bodies = bodies_;
  st.body_pair_shear.assign(body_pair_shear_.begin(), body_pair_shear_.end());
  pairs_.carry_history({}, st.pair_history);
  st.wall_history = wall_contacts_.carry_history({});
  st.body_history = body_contacts_.carry_history({}, bodies_);
  st.time = time_;
  st.steps = steps_;
  st.rebuilds = rebuilds_;
  st.body_list_rebuilds = body_rebuilds_;
  st.prunes = prunes_;
  st.pruning_active = pruning_active_;
  st.steps_since_selection = steps_since_selection_;
  return st;
}

void Simulation::validate_restored_state(const SimulationState& st) const {
  const ParticleStore& s = st.store;
  const std::size_t n = s.size();
  auto bad = [](const std::string& what) { throw Error("state: " + what); };
  bool sizes_ok = true;
  const_cast<ParticleStore&>(s).for_each_field([&](const auto& a) { sizes_ok &= a.size() == n; });
  if (!sizes_ok) bad("the particle arrays differ in length");
  if (st.table.materials() != st.config.materials)
    bad("the contact table does not match the number of materials");
  if (st.next_particle_id != n) bad("the next particle id does not match the particle count");
  std::vector<char> seen(n, 0);
  for (std::size_t i = 0; i < n; ++i) {
    if (s.id[i] >= st.next_particle_id || seen[s.id[i]])
      bad("particle " + std::to_string(i) + " has an invalid or repeated id");
    seen[s.id[i]] = 1;
    if (!(s.radius[i] > 0.0) || !(s.inv_mass[i] > 0.0) || !(s.inv_inertia[i] > 0.0))
      bad("particle id " + std::to_string(s.id[i]) + " has a non-positive radius or mass");
    if (s.material[i] >= st.config.materials)
      bad("particle id " + std::to_string(s.id[i]) + " has an unknown material");
  }
  for (const Plane& p : st.planes)
    if (p.material < 0 || p.material >= st.config.materials || !(norm2(p.normal) > 0.0))
      bad("a wall has an unknown material or a zero normal");
  if (st.wall_reaction.size() != st.planes.size()) bad("wall reactions do not match the walls");
  for (const LargeBody& b : st.bodies) {
    if (b.id >= st.next_body_id) bad("a large body has an invalid id");
    if (!(b.radius > 0.0) || !(b.mass > 0.0) || !(b.inertia > 0.0))
      bad("large body " + std::to_string(b.id) + " has a non-positive radius or mass");
    if (b.material < 0 || b.material >= st.config.materials)
      bad("large body " + std::to_string(b.id) + " has an unknown material");
    if (b.wall_shear.size() != b.sphere_count() * st.planes.size())
      bad("large body " + std::to_string(b.id) + " has a wall history of the wrong size");
    if (b.is_clump() && !(b.principal_inertia.x > 0.0 && b.principal_inertia.y > 0.0 &&
                          b.principal_inertia.z > 0.0))
      bad("clump " + std::to_string(b.id) + " has a non-positive principal moment");
    for (const Pebble& p : b.pebbles) {
      if (!(p.radius > 0.0) || !std::isfinite(norm2(p.offset)))
        bad("clump " + std::to_string(b.id) + " has a pebble of non-positive radius");
      if (std::sqrt(norm2(p.offset)) + p.radius > b.radius * (1 + 1e-12))
        bad("clump " + std::to_string(b.id) + " has a pebble beyond its bounding radius");
    }
    const Quaternion& q = b.orientation;
    if (b.is_clump() && !(std::abs(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z - 1.0) < 1e-9))
      bad("clump " + std::to_string(b.id) + " has an orientation that is not a unit quaternion");
  }
  for (const auto& c : st.pair_history)
    if (!(c.a < c.b && c.b < n)) bad("a sand-sand history entry names a particle out of range");
  for (const auto& w : st.wall_history)
    if (!(w.particle < n && w.wall < st.planes.size()))
      bad("a sand-wall history entry is out of range");
  for (std::size_t k = 1; k < st.bodies.size(); ++k)
    if (!(st.bodies[k - 1].id < st.bodies[k].id)) bad("the large bodies are not in id order");
  for (const auto& b : st.body_history)
    if (!(b.sand < n && std::any_of(st.bodies.begin(), st.bodies.end(), [&](const LargeBody& l) {
            return l.id == b.body && b.pebble < l.sphere_count();
          })))
      bad("a sand-body history entry is out of range");
  if (!(st.time >= 0.0)) bad("negative time");
}

Simulation::Simulation(const SimulationState& st, int threads)
    : Simulation([&] {
        SimulationConfig c = st.config;
        if (threads > 0) c.threads = threads;
        return c;
      }()) {
  validate_restored_state(st);
  table_ = st.table;
  pairs_.set_rolling(table_.rolls());  // (the walls' and bodies' come with their lists below)
  store_ = st.store;
  for (const std::uint16_t m : store_.material) note_sand_material(m);
  next_id_ = st.next_particle_id;
  next_body_id_ = st.next_body_id;
  index_of_id_.assign(next_id_, std::uint32_t(~0u));
  for (std::size_t i = 0; i < store_.size(); ++i) index_of_id_[store_.id[i]] = std::uint32_t(i);
  planes_ = st.planes;
  wall_reaction_ = st.wall_reaction;
  bodies_ = st.bodies;
  body_pair_shear_ = BodyPairShear(st.body_pair_shear.begin(), st.body_pair_shear.end());
  for (std::size_t i = 0; i < store_.size(); ++i)
    max_sand_radius_ = std::max(max_sand_radius_, store_.radius[i]);
  if (max_sand_radius_ > 0.0) configure_grid();
  snapshot_positions(ref_x_, ref_y_, ref_z_);
  time_ = st.time;
  steps_ = st.steps;
  pruning_active_ = st.pruning_active;
  steps_since_selection_ = st.steps_since_selection;
  check_time_step();
  step_checked_ = true;
  const Histories h{st.pair_history, st.wall_history, st.body_history};
  workers_->arena.execute([&] {
    rebuild(config_.ordering == Ordering::morton ? Ordering::morton : Ordering::none, &h);
  });
  rebuilds_ = st.rebuilds + 1;  // and this restore's own
  body_rebuilds_ = st.body_list_rebuilds;
  prunes_ = st.prunes;
  forces_valid_ = true;  // the forces of the captured evaluation travel with the state
}

}  // namespace dem
