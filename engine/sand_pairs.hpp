#pragma once
// The sand-sand Verlet pair list: a flat list of candidate pairs (i < j, i ascending, so the
// pairs of each i form a row), with the shear history and the per-pair output the kernel
// writes, plus a transposed index (the pairs in which a particle is j) for the force gather.
// Summation order is fixed by the list, so forces do not depend on the thread count.
#include <cstdint>
#include <vector>

#include "aligned.hpp"
#include "cell_grid.hpp"
#include "kernels/views.hpp"
#include "particle_store.hpp"

namespace dem {

struct CarriedShear {  // a contact's history across a rebuild, in the NEW indices
  std::uint32_t a, b;  // a < b
  double sx, sy, sz;   // shear spring on a
};

class SandPairs {
 public:
  std::size_t size() const { return i.size(); }

  // History of every closed-or-open pair with a non-zero spring, mapped to new indices
  // through new_of_old (the inverse of the re-ordering).
  void carry_history(const std::vector<std::uint32_t>& new_of_old,
                     std::vector<CarriedShear>& out) const;

  // Rebuilds the list from the binned grid: pairs with d < ri + rj + skin.
  void build(const CellGrid& grid, const ParticleStore& s, double skin,
             const std::vector<CarriedShear>& history, std::size_t block);

  PairArrays arrays();
  std::size_t row_begin(std::size_t p) const { return row_[p]; }
  std::size_t row_end(std::size_t p) const { return row_[p + 1]; }
  std::size_t col_begin(std::size_t p) const { return col_[p]; }
  std::size_t col_end(std::size_t p) const { return col_[p + 1]; }
  std::uint32_t col_pair(std::size_t t) const { return col_pair_[t]; }

  AlignedVector<std::uint32_t> i, j;
  AlignedVector<double> shear_x, shear_y, shear_z;
  AlignedVector<double> out;  // kOutStride doubles per pair (views.hpp)

 private:
  void resize(std::size_t n);
  void search_by_cell(const CellGrid& grid, const ParticleStore& s, double skin);
  void search_by_particle(const CellGrid& grid, const ParticleStore& s, double skin,
                          std::size_t block);
  std::vector<std::uint32_t> row_, col_, col_pair_, fill_;
  // per-block scratch, kept across rebuilds (fresh pages are expensive on a VM)
  std::vector<std::vector<std::uint32_t>> block_j_;
  std::vector<std::size_t> offset_;
};

}  // namespace dem
