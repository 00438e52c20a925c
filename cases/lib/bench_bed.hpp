#pragma once
// The benchmark bed: 76,801 spheres, radii 0.03-0.06 m, in a 5 x 5 m box with walls, under the
// peers' timing model (kn = 2e6, ks = 2e5 N/m, mu = 0.5, gamma_n = 190, gamma_t = 95 1/s,
// dt = 2e-5 s, skin 0.02 m). Loaded from $DEM_BED (a LAMMPS data file such as the peers'
// data.bed) or built once by settling an FCC lattice and cached in $DEM_BED_CACHE
// (default ./dem_bench_bed.data).
#include <memory>
#include <string>

#include "engine/lammps_data.hpp"
#include "engine/simulation.hpp"

namespace dem::cases {

const DataFile& large_bed();
PairParams peer_timing_model();
// Beds of other sizes from the same settled bed: n x n copies side by side in x and y, then
// (if crop > 0) only the spheres that lie wholly within x, y < crop; the box shrinks or grows
// to match.
DataFile tiled_bed(const DataFile& bed, int n, double crop);
std::unique_ptr<Simulation> bed_simulation(const DataFile& bed, int threads, KernelKind kernel,
                                           Ordering ordering = Ordering::morton,
                                           double inner_skin = 0.0);
// A bed from a checkpoint (`dem prepare`, an impact's state): its sand (positions, radii,
// densities, velocities, spins) and its domain as the box; walls, contact model and histories
// are not taken (the bench applies the peers' model). Throws dem::Error on a bad checkpoint.
DataFile bed_from_checkpoint(const std::string& path);
// A bed file: a checkpoint (looks_like_checkpoint) or else a LAMMPS data file.
DataFile read_bed(const std::string& path);
// A kinematic sphere (the peers' 0.5 m rock, 1144 kg, by default) 5 mm above the highest grain
// under it at the centre of the box, moving down at `speed`.
BodyId push_rock(Simulation& sim, double speed, double radius = 0.5);
// A seeded random memory order (Simulation::rebuild_in_order): what the Morton order is worth.
void shuffle_order(Simulation& sim, std::uint32_t seed = 12345u);

}  // namespace dem::cases
