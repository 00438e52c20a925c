#pragma once
// Rigid planar walls (axis-aligned box faces or general planes) and the sand-wall contact list.
#include <cstdint>
#include <vector>

#include "aligned.hpp"
#include "box.hpp"
#include "kernels/views.hpp"
#include "particle_store.hpp"

namespace dem {

struct Plane {
  Vec3d point;   // any point of the plane, m
  Vec3d normal;  // unit normal pointing into the domain
  int material = 0;
};

// The five faces of a box open at the top (or all six).
std::vector<Plane> box_walls(const Box& box, bool open_top, int material);

struct WallShear {  // history of a sand-wall contact in NEW particle indices
  std::uint32_t particle;
  std::uint16_t wall;
  Vec3d shear;
};

class WallContacts {
 public:
  std::size_t size() const { return particle.size(); }
  std::vector<WallShear> carry_history(const std::vector<std::uint32_t>& new_of_old) const;
  // Entries for centres within r + skin of a plane, sorted by particle then wall.
  void build(const ParticleStore& s, const std::vector<Plane>& planes, double skin,
             const std::vector<WallShear>& history, std::size_t block);
  // Forces on the particles (scalar law, parallel over blocks of entries).
  void compute(const SphereArrays& s, const std::vector<Plane>& planes, const ParamTable& t,
               double dt, std::size_t block);
  // Force of the sand on each wall, summed in entry order (deterministic).
  void wall_reactions(std::vector<Vec3d>& per_wall) const;
  std::size_t first_entry_of(std::uint32_t p) const;  // entries are sorted by particle

  AlignedVector<std::uint32_t> particle;
  AlignedVector<std::uint16_t> wall;
  AlignedVector<double> shear_x, shear_y, shear_z, force_x, force_y, force_z, torque_x, torque_y,
      torque_z;
};

}  // namespace dem
