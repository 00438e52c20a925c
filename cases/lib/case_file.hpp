#pragma once
// Case files (TOML): a bed to prepare, and an impact case (contact model, rock, run settings,
// impact series) that starts from a prepared bed. Everything is checked before any work starts.
// The keys are documented in docs/CASES.md.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "bed.hpp"
#include "engine/simulation_config.hpp"

namespace dem::cases {

// The contact law of a stage, for the three materials: sand (0), walls (1), rock (2).
struct ContactModel {
  std::string stiffness = "deformability";       // "deformability" (PFC rule) or "given"
  double estar = 30e6;                           // Pa (deformability)
  double kappa = 10.0;                           // kn / ks
  double kn_sand = 0, kn_wall = 0, kn_rock = 0;  // N/m (given): sand-sand, sand-wall, sand-rock
  double friction = 0.5;
  std::string damping = "local";  // "local" (alpha on the sand) or "viscous" (dashpot ratio)
  double local_damping = 0.01;    // alpha
  double viscous_ratio = 0.0;     // critical damping ratio of the dashpots (normal and shear)
  // The sand-rock stiffness (deformability): "ball" (PFC ball-ball: rbar = r, L = r + R, the
  // literal reading), "facet" (as a grain on a wall: rbar = L = r), "estar" (ball-ball with its
  // own modulus rock_estar). With stiffness = "given", kn_rock.
  std::string rock_stiffness = "ball";
  double rock_estar = 0.0;  // Pa (rock_stiffness = "estar")
  // PFC's rolling resistance (rrlinear, kernels/contact_law.hpp): mu_r of the sand-sand and
  // sand-wall contacts, and of the sand-rock ones (< 0: the same); 0: off (the spec).
  double rolling_friction = 0.0;
  double rock_rolling_friction = -1.0;
  double sand_rock_rolling() const {
    return rock_rolling_friction < 0.0 ? rolling_friction : rock_rolling_friction;
  }
  // The law's edge cases (kernels/contact_law.hpp): the spec's, or LAMMPS's ("law" sets all
  // three; normal_force, friction_cap and spring_frame each one).
  LawPolicy law{};
};

// The names of a policy's choices, as case files and summaries spell them.
const char* to_string(NormalForce v);
const char* to_string(FrictionCap v);
const char* to_string(SpringFrame v);

struct BedCase {
  std::string file;  // where it was read from
  std::string name;
  BedSpec spec;
  std::string source = "lattice";  // "lattice" (settled here) or "data" (a LAMMPS data file)
  std::string data_file;           // for source = "data", relative to the case file
  double target_porosity = 0.35, porosity_tolerance = 0.01;
  // preparation: frictionless compaction, then settling with the real friction
  double time_step = 0.0;  // s; 0: 0.25 x the critical estimate
  ContactModel contact;
  double compaction_friction = 0.0;
  double settle_damping = 0.7;    // local damping while settling
  double compaction_time = 3.0;   // s, at most
  double settle_time = 1.0;       // s, at most (with the real friction)
  double ke_per_particle = 1e-6;  // J: settled when the mean kinetic energy is below this
  // How the packing is made: "lattice" (an FCC lattice falls into the box, is compacted without
  // friction, then settles with it) or "expansion" (PFC's radius expansion: the grains placed at
  // random, without overlaps, at initial_scale of their radii in the box closed at the height
  // that gives the target porosity; gravity off, the radii grown to full size in
  // expansion_stages equal steps cycled over expansion_time with expansion_friction; cycled to
  // equilibrium (compaction_time at most); then the lid removed, gravity on and the real
  // friction, settled (settle_time at most)).
  std::string method = "lattice";
  double initial_scale = 0.5;
  int expansion_stages = 10;
  double expansion_time = 0.5;
  double expansion_friction = 0.0;
  std::string key() const;  // identifies the prepared state (spec and preparation)
};

struct RockSpec {
  double radius = 0.5;  // m (a block: the radius of the sphere of its volume, for the formula)
  double mass = 0.0;    // kg (0: from density)
  double density = 2187.0;
  double gap = 0.005;          // m between the rock's lowest point and the first grain below it
  double local_damping = 0.0;  // alpha on the rock (PFC damps every ball unless told; spec: 0)
  // "sphere" (one rigid ball, the spec's) or "block": a rigid clump of pebbles of pebble_radius
  // on a regular grid filling the box block (x, y, z extents, m; face down, axis-aligned)
  std::string shape = "sphere";
  Vec3d block;
  double pebble_radius = 0.0;
  double rock_mass() const;
  std::vector<Vec3d> pebble_offsets() const;  // a block's pebbles from its centre
  double half_height() const { return shape == "block" ? 0.5 * block.z : radius; }
};

struct RunSettings {
  double time_step = 0.0;             // s; 0: 0.25 x the critical estimate
  std::vector<double> heights{50.0};  // m
  double max_time = 0.25;             // s after the first contact
  double rest_speed = 0.05;           // m/s: at rest below this ...
  double rest_time = 0.02;            // ... for this long, without contact force change
  bool end_on_rebound = true;         // a rock that has left the bed ends the impact (else it falls
                                      // back, and only rest or max_time end it)
  double settle_time = 0.05;          // s of settling after each impact (rock deleted)
  double settle_ke = 0.0;             // J per particle: stop settling earlier below this
  double settle_ratio = 0.0;          // ... or below this mean unbalanced force / mean weight
  double settle_damping = -1.0;   // local damping on the sand while settling (< 0: the impact's)
  double output_interval = 1e-4;  // s between CSV rows
  std::string snapshots = "cut";  // "cut" (a slab through the impact point), "full", "none"
  int threads = 2;
  double max_overlap = 1.0;      // instability guard: any contact's overlap / the grain's radius
  bool force_time_step = false;  // run a time step above the stability limit anyway
};

struct SeriesSpec {
  std::string name;
  std::vector<std::array<double, 2>> points;  // impact points (x, y) relative to the bed centre
};

struct ImpactCase {
  std::string file, name, description, variant;  // variant: "friction=0.3" in a sweep
  BedCase bed;
  ContactModel contact;
  RockSpec rock;
  RunSettings run;
  std::vector<SeriesSpec> series;
  std::vector<std::string> overrides;  // the --set overrides it was read with (to read it again)
  std::string settings_key() const;    // everything but the series, heights and output
};

// sqrt(m/k) of the lightest grain of the bed spec against its stiffest contact (the engine's
// estimate, before any bed exists): for checking a case's time step before any work.
double critical_time_step_estimate(const ImpactCase& c);

// Reads a bed file (the [bed] and [preparation] tables).
BedCase load_bed_case(const std::string& path, const std::vector<std::string>& overrides = {});
// Reads an impact case; a [sweep] table gives lists of values for keys, and one case is
// returned per combination (all checked before any runs). `overrides` are --set key=value.
std::vector<ImpactCase> load_impact_case(const std::string& path,
                                         const std::vector<std::string>& overrides = {});

}  // namespace dem::cases
