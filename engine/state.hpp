#pragma once
// Everything a simulation needs to continue exactly where it stopped: the particles (in their
// current order), walls, large bodies, contact histories and the list bookkeeping that steers
// future steps. Captured by Simulation::capture_state() as it is; the restore rebuilds the lists
// from it (a full rebuild, the same for every restore of it).
#include <cstdint>
#include <utility>
#include <vector>

#include "contact_table.hpp"
#include "large_bodies.hpp"
#include "particle_store.hpp"
#include "sand_pairs.hpp"
#include "simulation_config.hpp"
#include "walls.hpp"

namespace dem {

struct SimulationState {
  SimulationConfig config;
  ContactTable table;
  ParticleStore store;  // current order (Morton order of the last rebuild)
  ParticleId next_particle_id = 0;
  BodyId next_body_id = 0;
  std::vector<Plane> planes;
  std::vector<Vec3d> wall_reaction;
  std::vector<LargeBody> bodies;
  std::vector<std::pair<std::pair<BodyId, BodyId>, Vec3d>> body_pair_shear;
  std::vector<CarriedShear> pair_history;  // current indices, a < b
  std::vector<WallShear> wall_history;     // current indices, sorted by (particle, wall)
  std::vector<BodyShear> body_history;     // current indices, sorted by (sand, body id)
  double time = 0.0;
  std::uint64_t steps = 0, rebuilds = 0, body_list_rebuilds = 0, prunes = 0;
  bool pruning_active = true;
  std::uint64_t steps_since_selection = 0;
};

}  // namespace dem
