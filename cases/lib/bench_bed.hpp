#pragma once
// The benchmark bed: 76,801 spheres, radii 0.03-0.06 m, in a 5 x 5 m box with walls, under the
// peers' timing model (kn = 2e6, ks = 2e5 N/m, mu = 0.5, gamma_n = 190, gamma_t = 95 1/s,
// dt = 2e-5 s, skin 0.02 m). Loaded from $DEM_BED (a LAMMPS data file such as the peers'
// data.bed) or built once by settling an FCC lattice and cached in $DEM_BED_CACHE
// (default ./dem_bench_bed.data).
#include <memory>
#include <optional>
#include <string>

#include "engine/lammps_data.hpp"
#include "engine/simulation.hpp"

namespace dem::cases {

const DataFile& large_bed();
PairParams peer_timing_model();

// The contact model a benchmark runs (`dem bench --model`):
// - peers: the peers' timing model above (one material; the kernels' specialised fast path);
// - paper: the paper's literal model (cases/paper-literal/: the deformability rule per pair,
//   E* = 30 MPa, kappa = 10, mu = 0.5, local damping 0.01 on the sand, the rock's contacts by the
//   ball-ball rule) at the paper's time step rule (0.25 x the critical estimate);
// - lammps-validation: the LAMMPS cross-check's (cases/validation/lammps_impact.toml: stiffness
//   given per material pair, kn = 2.120575e6 / 4.241150e6 / 3.501867e5 N/m for sand-sand,
//   sand-wall, sand-rock, critical damping ratio 0.01 in both dashpots, dt = 2e-5 s).
// The last two use the case layer's three materials (sand, walls, rock).
enum class BenchModel { peers, paper, lammps_validation };
const char* to_string(BenchModel m);
std::optional<BenchModel> bench_model_from_string(const std::string& name);
// Beds of other sizes from the same settled bed: n x n copies side by side in x and y, then
// (if crop > 0) only the spheres that lie wholly within x, y < crop; the box shrinks or grows
// to match.
DataFile tiled_bed(const DataFile& bed, int n, double crop);
std::unique_ptr<Simulation> bed_simulation(const DataFile& bed, int threads, KernelKind kernel,
                                           Ordering ordering = Ordering::morton,
                                           double inner_skin = 0.0,
                                           BenchModel model = BenchModel::peers);
// A bed from a checkpoint (`dem prepare`, an impact's state): its sand (positions, radii,
// densities, velocities, spins) and its domain as the box; walls, contact model and histories
// are not taken (the bench applies the peers' model). Throws dem::Error on a bad checkpoint.
DataFile bed_from_checkpoint(const std::string& path);
// A bed file: a checkpoint (looks_like_checkpoint) or else a LAMMPS data file.
DataFile read_bed(const std::string& path);
// A kinematic sphere (the peers' 0.5 m rock, 1144 kg, by default) 5 mm above the highest grain
// under it at the centre of the box, moving down at `speed`.
// (material: the rock's; kRock under the three-material models)
BodyId push_rock(Simulation& sim, double speed, double radius = 0.5, int material = 0);
// A seeded random memory order (Simulation::rebuild_in_order): what the Morton order is worth.
void shuffle_order(Simulation& sim, std::uint32_t seed = 12345u);

}  // namespace dem::cases
