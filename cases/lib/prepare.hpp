#pragma once
// Bed preparation (spec section 4): an FCC lattice of seeded radii falls into the box and is
// compacted without friction, then settles with the real friction; or a bed is imported from a
// LAMMPS data file. The prepared state is a checkpoint, reused by every run that needs it.
#include <functional>
#include <string>

#include "case_file.hpp"
#include "engine/simulation.hpp"
#include "engine/state.hpp"

namespace dem::cases {

// The three materials of every case.
inline constexpr int kSand = 0, kWall = 1, kRock = 2, kMaterials = 3;

struct BedReport {
  std::size_t particles = 0;
  double surface_m = 0;       // mean top surface (spec section 5), m above the floor
  double porosity = 0;        // interior: 3 rmax from walls, floor and surface
  double coordination = 0;    // mean sand-sand contacts per grain
  double kinetic_energy = 0;  // J, sand
  double simulated_s = 0;     // preparation time simulated
  double wall_s = 0;          // preparation wall time
};

// Mean top surface: columns ~2 rmax wide, highest grain top in each, mean over the columns at
// least 2 rmax from the walls.
double top_surface(const Simulation& sim, const Box& box, double rmax);
// Porosity of the interior region (centres inside, sphere volumes summed).
double interior_porosity(const Simulation& sim, const Box& box, double rmax, double surface);
BedReport measure_bed(const Simulation& sim, const Box& box, double rmax);

// The contact table of a stage (sand, walls, rock) from a contact model.
ContactTable contact_table(const ContactModel& m);

using ProgressFn = std::function<void(const std::string& line)>;

struct PreparedBed {
  SimulationState state;
  BedReport report;
  std::string checkpoint;  // where it is stored
  bool reused = false;
};

// Prepares the bed (or imports it) and stores it in `checkpoint_path` (atomic write).
PreparedBed prepare_bed(const BedCase& bed, int threads, const std::string& checkpoint_path,
                        const ProgressFn& progress);
// Where a bed's checkpoint lives in a cache directory: <dir>/<name>-<hash of the spec>.ckpt
std::string bed_checkpoint_path(const std::string& cache_dir, const BedCase& bed);
// Reuses the checkpoint if it exists (and was made from the same spec), else prepares.
PreparedBed load_or_prepare_bed(const BedCase& bed, int threads, const std::string& cache_dir,
                                const ProgressFn& progress);
// A bed given by the user: a checkpoint (.ckpt) or a LAMMPS data file (anything else).
PreparedBed load_bed_file(const std::string& path, const BedCase& bed, int threads);

std::string bed_report_toml(const BedReport& r, const std::string& key);
BedReport bed_report_from_toml(const std::string& text, const std::string& source,
                               std::string* key = nullptr);

}  // namespace dem::cases
