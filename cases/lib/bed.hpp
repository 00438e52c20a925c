#pragma once
// Beds of sand: seeded radii, an FCC lattice start, and loading a peer code's data file.
#include <cstdint>
#include <string>
#include <vector>

#include "engine/lammps_data.hpp"
#include "engine/simulation.hpp"

namespace dem::cases {

enum class RadiusDistribution { gaussian, uniform };

struct BedSpec {
  Box box{{0, 0, 0}, {5, 5, 2}};
  std::size_t count = 76801;
  double rmin = 0.03, rmax = 0.06;
  RadiusDistribution distribution = RadiusDistribution::gaussian;
  double sigma_fraction = 1.0 / 6.0;  // standard deviation = (rmax - rmin) * this
  std::uint32_t seed = 12345;
  double density = 2600.0;
};

// E[4/3 pi r^3] of the radius distribution (numerical integration of the truncated normal).
double mean_sphere_volume(const BedSpec& spec);

// Seeded radii: truncated normal (mean at the middle, sd = range * sigma_fraction) or uniform.
std::vector<double> seeded_radii(const BedSpec& spec);

// Spheres on an FCC lattice of nearest-neighbour distance 2 rmax (+1 mm) filling the box's
// plan area layer by layer from the floor: no overlaps, ready to be settled under gravity.
std::vector<SphereSpec> lattice_bed(const BedSpec& spec);

// The grains at `scale` of their seeded radii (seeded_radii), placed one by one at uniformly
// random points of the box's plan area x [floor, floor + height] with no overlap (with each
// other or the walls): the start of PFC's radius expansion. Refused when a grain finds no room.
std::vector<SphereSpec> random_loose_bed(const BedSpec& spec, double height, double scale);

// Adds the type-1 spheres of a data file as sand (material `sand_material`); returns how many.
std::size_t add_sand_from_data(Simulation& sim, const DataFile& data, int sand_material = 0);

// Settles under gravity with strong local damping until the mean kinetic energy per particle
// is below `ke_per_particle` (J) or `max_time` (s) has passed. Returns the simulated time.
double settle(Simulation& sim, double max_time, double ke_per_particle, double damping = 0.7,
              std::uint64_t chunk = 500);

}  // namespace dem::cases
