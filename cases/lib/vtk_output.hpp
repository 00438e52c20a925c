#pragma once
// ParaView output: VTK XML PolyData (.vtp) snapshots of the particles and a .pvd collection.
#include <string>
#include <utility>
#include <vector>

#include "engine/simulation.hpp"

namespace dem::cases {

struct SnapshotSelection {
  bool cut = true;               // only a vertical slab through the impact point ...
  double y = 0, half_width = 0;  // ... |y - y0| < half_width
};

// Points: sand grains (type 1) and large bodies (type 2); arrays: radius, velocity,
// displacement_z (vertical displacement since the prepared state, by id), id, type.
std::string vtp_snapshot(const Simulation& sim, const std::vector<double>& z0_by_id,
                         const SnapshotSelection& sel);
// The cut as CSV (x, z, radius, displacement_z) for the snapshot figure.
std::string cut_csv(const Simulation& sim, const std::vector<double>& z0_by_id,
                    const SnapshotSelection& sel);
// A .pvd collection: (time or index, file name relative to the .pvd).
std::string pvd_collection(const std::vector<std::pair<double, std::string>>& files);

}  // namespace dem::cases
