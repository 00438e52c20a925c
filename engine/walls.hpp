#pragma once
// Rigid planar walls (axis-aligned box faces or general planes) and the sand-wall contact list.
#include <cmath>
#include <cstdint>
#include <utility>
#include <vector>

#include "aligned.hpp"
#include "box.hpp"
#include "kernels/deepest_overlap.hpp"
#include "kernels/plane.hpp"
#include "kernels/views.hpp"
#include "kernels/wall_kernels.hpp"
#include "particle_store.hpp"

namespace dem {

// The five faces of a box open at the top (or all six).
std::vector<Plane> box_walls(const Box& box, bool open_top, int material);

struct WallShear {  // history of a sand-wall contact in NEW particle indices
  std::uint32_t particle;
  std::uint16_t wall;
  Vec3d shear;
  Vec3d rolling{};  // the rolling spring (N m; zero without rolling resistance)
};

class WallContacts {
 public:
  std::size_t size() const { return particle.size(); }
  // new_of_old empty: the order is unchanged
  std::vector<WallShear> carry_history(const std::vector<std::uint32_t>& new_of_old) const;
  // Entries for the n listed centres within r + skin of a plane, sorted by particle then wall.
  void build(const ListedCentres& at, std::size_t n, const std::vector<Plane>& planes, double skin,
             const std::vector<WallShear>& history, std::size_t block);
  // Partial rebuild: the moved particles' entries made again at their listed centres, the
  // others' kept; every kept contact keeps its spring.
  void refresh(const ListedCentres& at, std::size_t n, const std::uint8_t* moved,
               const std::vector<Plane>& planes, double skin, std::size_t block);
  // Forces on the particles of entries [begin, end); the gather calls it for the entries of
  // each particle block just before it sums them (the entries are still in cache). Vector law
  // when every wall is a whole plane, else (a disc among them) the scalar one for every entry.
  // Returns the deepest of these contacts (for the guard).
  DeepestOverlap compute(const SphereArrays& s, const std::vector<Plane>& planes,
                         const ParamTable& t, double dt, std::size_t begin, std::size_t end);
  // (both: kernels/wall_kernels.hpp on entries())
  DeepestOverlap compute_scalar(const SphereArrays& s, const std::vector<Plane>& planes,
                                const ParamTable& t, double dt, std::size_t begin, std::size_t end);
  // Force of the sand of entries [begin, end) on each wall, subtracted from per_wall in entry
  // order (deterministic).
  void subtract_reactions(std::size_t begin, std::size_t end, Vec3d* per_wall) const;
  std::size_t first_entry_of(std::uint32_t p) const;  // entries are sorted by particle

  AlignedVector<std::uint32_t> particle;
  AlignedVector<std::uint16_t> wall;
  AlignedVector<double> shear_x, shear_y, shear_z, force_x, force_y, force_z, torque_x, torque_y,
      torque_z;
  AlignedVector<double> dissipated;  // J over the last step, with the energy ledger (else 0)
  AlignedVector<double> roll_x, roll_y, roll_z;  // rolling springs (zero without the term)
  WallEntries entries();                         // the arrays as the kernels see them
  void drop_rolling();  // every rolling spring zeroed (the table no longer resists rolling)

 private:
  using Entry = std::pair<std::uint32_t, std::uint16_t>;  // particle, wall
  static void list_particle(const ListedCentres& at, std::size_t p,
                            const std::vector<Plane>& planes, double skin, std::vector<Entry>& out);
  void assign(const std::vector<std::vector<Entry>>& local, const std::vector<WallShear>& history);
};

}  // namespace dem
