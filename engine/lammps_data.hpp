#pragma once
// LAMMPS / LIGGGHTS data files, atom_style sphere (granular): the Atoms lines are
// `id type diameter density x y z [ix iy iz]`, the optional Velocities lines
// `id vx vy vz wx wy wz`. Used to hand the same bed to this engine and to the peer codes.
#include <cstdint>
#include <string>
#include <vector>

#include "box.hpp"

namespace dem {

class Simulation;

struct DataSphere {
  std::uint64_t id = 0;
  int type = 1;
  double diameter = 0, density = 0;
  Vec3d position, velocity, spin;
};

struct DataFile {
  Box box;
  std::vector<DataSphere> spheres;
};

// Throws dem::Error naming the file, the line and what was expected.
DataFile read_lammps_data(const std::string& path);

// The sand of `sim` (and its large bodies as type 2), box lower corner kept as in the domain.
void write_lammps_data(const std::string& path, const Simulation& sim, const std::string& title);

}  // namespace dem
