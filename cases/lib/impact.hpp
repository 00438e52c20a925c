#pragma once
// One rockfall impact (spec section 5): the rock is created just above the sand under the
// impact point, moving down at sqrt(2 g H); time zero is its first contact; force, penetration,
// rock motion and bed kinetic energy are recorded every step; the impact ends at rest, when the
// rock has left the bed, or at the case's maximum time. Then the rock is deleted and the bed
// settles.
#include <atomic>
#include <functional>
#include <string>
#include <vector>

#include "case_file.hpp"
#include "engine/simulation.hpp"

namespace dem::cases {

struct ImpactSample {
  double t, force_z, force, penetration, rock_z, rock_vz, bed_kinetic;
  double wall_force_z, normal_sum, force_ma;  // kN: walls on the rock; sum |Fn| of the sand; M(a+g)
};

struct ImpactResult {
  int index = 0;            // 1, 2, ... in the series
  double x_m = 0, y_m = 0;  // impact point, box coordinates
  double height_m = 0, v0 = 0;
  // The impact force: the vertical resultant of the sand's contact forces on the rock (spec
  // section 5); the walls' force on the rock is kept apart. Alternatives a paper may have meant:
  // the sum of the magnitudes of the sand's normal contact forces, and M (a + g) from the
  // rock's acceleration (a drop weight's accelerometer; includes walls and the rock's damping).
  double peak_force_kN = 0, peak_force_magnitude_kN = 0, peak_time_s = 0;
  double peak_wall_force_kN = 0;      // 0: the rock never touched the floor or a side wall
  double first_wall_contact_s = NAN;  // when it first did
  double peak_normal_sum_kN = 0, peak_force_ma_kN = 0;
  double contact_duration_s = 0;  // first contact until the force falls below the rock's weight
  bool duration_complete = true;  // false: the force never fell below the weight
  // Penetration (depth of the rock's lowest point below the initial surface): at the peak
  // force, at the end of the force pulse (first F < M g after the peak), the maximum, when the
  // impact ended (residual), and at rest (the residual of an impact that ended at rest).
  double penetration_at_peak_m = 0, penetration_pulse_end_m = NAN;
  double max_penetration_m = 0, max_penetration_time_s = 0, residual_penetration_m = 0;
  double penetration_at_rest_m = NAN;
  double penetration_50ms_m = NAN, penetration_100ms_m = NAN;
  double rebound_speed_m_s = 0;  // the rock's largest upward speed after the peak
  // The deepest contacts of the impact, overlap over the grain's radius (the guard,
  // run.max_overlap, compares them): sand-sand, sand-wall, sand-rock. NaN: not recorded (an older
  // result).
  double deepest_sand_overlap = 0, deepest_wall_overlap = 0, deepest_rock_overlap = 0;
  std::string ended_by;  // "rest", "left the bed", "max_time"
  double end_time_s = 0, end_speed_m_s = 0;
  std::uint64_t steps = 0;
  double wall_s = 0;
  // Where the wall time went: the engine's phases over the impact's steps, and its list
  // maintenance (full and partial rebuilds, inner-list re-selections). Zero for a result stored
  // by an older version.
  PhaseTimes phases;
  std::uint64_t rebuilds = 0, partial_rebuilds = 0, prunes = 0;
  BodyId rock = 0;  // still in the simulation when run_impact returns (not saved)
};

class Interrupted : public std::runtime_error {
 public:
  Interrupted() : std::runtime_error("interrupted") {}
};

struct ImpactContext {
  const ImpactCase* c = nullptr;
  double surface_z = 0;  // the series' initial top surface: its height z in the domain, m
  const std::atomic<bool>* stop = nullptr;
  std::function<void(double t, const ImpactResult& so_far)> progress;  // every ~0.5 s wall
};

// Applies the impact stage's contact law, damping and time step to the simulation.
void apply_impact_stage(Simulation& sim, const ImpactCase& c);
// Height of the rock's centre that puts its lowest point `gap` above the first grain it would
// touch falling straight down at (x, y).
double rock_start_height(const Simulation& sim, double x, double y, double radius, double gap);

ImpactResult run_impact(Simulation& sim, const ImpactContext& ctx, int index, double height,
                        double x, double y, std::vector<ImpactSample>& samples);
// The rock is left in the simulation (for a snapshot); remove it with remove_large_body(r.rock).
// Lets the bed settle after the rock was removed: for run.settle_time, or less when the mean
// kinetic energy per grain falls below run.settle_ke or the unbalanced-force ratio below
// run.settle_ratio; with run.settle_damping as the sand's local damping when it is given.
// Returns the simulated settling time.
double settle_after_impact(Simulation& sim, const ImpactContext& ctx);

// The per-impact results by their summary.json names (for calibration targets): every number
// of ImpactResult, and as 0/1 touched_wall and ended_at_max_time. NaN where undefined.
const std::vector<std::string>& impact_observables();
double impact_observable(const ImpactResult& r, const std::string& name);  // throws if unknown

std::string impact_result_toml(const ImpactResult& r);
ImpactResult impact_result_from_toml(const std::string& text, const std::string& source);
std::string impact_csv(const std::vector<ImpactSample>& samples);
inline constexpr const char* kImpactCsvHeader =
    "time_s,force_z_kN,force_kN,penetration_m,rock_z_m,rock_vz_m_s,bed_kinetic_J,"
    "wall_force_z_kN,normal_sum_kN,force_ma_kN";

}  // namespace dem::cases
