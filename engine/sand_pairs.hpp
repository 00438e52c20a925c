#pragma once
// The sand-sand pair lists, two levels (as GROMACS' dynamic pruning):
// - the outer Verlet list: candidates with d < ri + rj + skin, found in the cell grid at a
//   rebuild (when a particle has moved half the skin);
// - the inner list the kernel runs on: the outer pairs with d < ri + rj + inner_skin,
//   re-selected from the outer list (cheap, no grid) when a particle has moved half the inner
//   skin. Every contact is in it, so the physics is that of the outer list, bitwise.
// The inner list is flat (i < j, i ascending, so the pairs of each i form a row), with the shear
// history, the per-pair output record the kernel writes, and for the force gather one run of
// entries per particle: the pairs in which it is i (its row), then those in which it is j (its
// column). Summation order is fixed by the list, so forces do not depend on the thread count.
#include <algorithm>
#include <cstdint>
#include <vector>
#include <xsimd/xsimd.hpp>  // XSIMD_WITH_AVX512F and the intrinsics

#include "aligned.hpp"
#include "cell_grid.hpp"
#include "kernels/views.hpp"
#include "particle_store.hpp"

namespace dem {

struct PairSums {  // what the pairs of one particle add up to
  Vec3d force, torque;
  double max_half_overlap = 0.0;
};

struct CarriedShear {  // a contact's history across a rebuild, in the NEW indices
  std::uint32_t a, b;  // a < b
  double sx, sy, sz;   // shear spring on a
};

class SandPairs {
 public:
  std::size_t size() const { return i.size(); }

  // History of every closed-or-open pair with a non-zero spring, mapped to new indices
  // through new_of_old (the inverse of the re-ordering; empty: the order is unchanged).
  void carry_history(const std::vector<std::uint32_t>& new_of_old,
                     std::vector<CarriedShear>& carried) const;

  // Rebuilds the outer list from the binned grid (d < ri + rj + skin), then selects the inner.
  void build(const CellGrid& grid, const ParticleStore& s, double skin, double inner_skin,
             const std::uint8_t* keep_all, const std::vector<CarriedShear>& history,
             std::size_t block);
  // Re-selects the inner list from the outer one, same order: the pairs with d < ri + rj +
  // inner_skin, and every outer pair of a particle flagged in keep_all (may be null).
  void select(const ParticleStore& s, double inner_skin, const std::uint8_t* keep_all,
              const std::vector<CarriedShear>& history, std::size_t block);
  std::size_t candidate_count() const { return outer_j_.size(); }

  PairArrays arrays();
  std::size_t row_begin(std::size_t p) const { return row_[p]; }
  std::size_t row_end(std::size_t p) const { return row_[p + 1]; }
  // The gather's view: the pairs of particle p are entries [entry_begin(p), entry_begin(p + 1)),
  // its row (p is i) then its column (p is j, marked by kColumn), each in pair order.
  static constexpr std::uint32_t kColumn = 0x80000000u;
  std::size_t entry_begin(std::size_t p) const { return row_[p] + col_[p]; }
  const std::uint32_t* entries() const { return entries_.data(); }
  std::size_t entry_count() const { return entries_.size(); }
  // The sum over the records of particle p (radius r) in entry order: the force as stored
  // where p is i and its opposite where p is j; the torque (r - g/2) n x Fs of each.
  PairSums sum_of(std::size_t p, double r) const;

  AlignedVector<std::uint32_t> i, j;
  AlignedVector<double> shear_x, shear_y, shear_z;
  AlignedVector<double> out;  // kOutStride doubles per pair (views.hpp)

 private:
  void resize(std::size_t n);
  std::size_t search_by_cell(const CellGrid& grid, const ParticleStore& s, double skin);
  std::size_t search_by_particle(const CellGrid& grid, const ParticleStore& s, double skin,
                                 std::size_t block);
  std::vector<std::uint32_t> row_, col_, fill_;  // CSR of the rows, column counts, fill cursors
  AlignedVector<std::uint32_t> entries_;
  std::vector<std::uint32_t> outer_row_;  // CSR of the outer list
  AlignedVector<std::uint32_t> outer_j_;
  // per-block scratch, kept across rebuilds (fresh pages are expensive on a VM)
  std::vector<ScratchVector<std::uint32_t>> block_j_;
  std::vector<std::size_t> offset_;
};

namespace detail {
inline constexpr std::size_t kGatherPrefetch = 16;  // entries ahead (about two particles)
}

inline PairSums SandPairs::sum_of(std::size_t p, double r) const {
  const std::uint32_t* entry = entries_.data();
  const std::size_t count = entries_.size();
  const double* records = out.data();
  PairSums sum;
  const std::size_t e0 = entry_begin(p), e1 = entry_begin(p + 1);
  const auto prefetch_ahead = [&](std::size_t e) {  // the column records are scattered
    if (e + detail::kGatherPrefetch < count)
      __builtin_prefetch(records + kOutStride * (entry[e + detail::kGatherPrefetch] & ~kColumn));
  };
#if XSIMD_WITH_AVX512F
  // One record is one 8-lane register [F g/2 | M 0]: lanes 0-2 gather +-F, lanes 4-6 the torque
  // (r - g/2) M, with one fused multiply-add per record (+-1 * F is exact: the same sums).
  const __m512d plus = _mm512_setr_pd(1, 1, 1, 0, 0, 0, 0, 0);
  const __m512d minus = _mm512_setr_pd(-1, -1, -1, 0, 0, 0, 0, 0);
  const __m512d radius = _mm512_set1_pd(r);
  const __m512i lane3 = _mm512_set1_epi64(3);
  __m512d acc = _mm512_setzero_pd(), largest = _mm512_setzero_pd();
  for (std::size_t e = e0; e < e1; ++e) {
    prefetch_ahead(e);
    const std::uint32_t code = entry[e];
    const __m512d rec = _mm512_load_pd(records + kOutStride * (code & ~kColumn));
    const __m512d half = _mm512_maskz_permutexvar_pd(0xFF, lane3, rec);  // g/2 in every lane
    const __m512d factor =
        _mm512_mask_sub_pd((code & kColumn) != 0 ? minus : plus, 0xF0, radius, half);
    acc = _mm512_fmadd_pd(factor, rec, acc);
    largest = _mm512_maskz_max_pd(0xFF, largest, rec);  // maskz: no GCC 12 false warning
  }
  alignas(64) double a[8], m[8];
  _mm512_store_pd(a, acc), _mm512_store_pd(m, largest);
  sum.force = {a[0], a[1], a[2]}, sum.torque = {a[4], a[5], a[6]}, sum.max_half_overlap = m[3];
#else
  for (std::size_t e = e0; e < e1; ++e) {
    prefetch_ahead(e);
    const std::uint32_t code = entry[e];
    const double* o = records + kOutStride * (code & ~kColumn);
    const double sign = (code & kColumn) != 0 ? -1.0 : 1.0;  // f + (-F) is exactly f - F
    sum.force += sign * Vec3d{o[0], o[1], o[2]};
    sum.torque += (r - o[3]) * Vec3d{o[4], o[5], o[6]};
    sum.max_half_overlap = std::max(sum.max_half_overlap, o[3]);
  }
#endif
  return sum;
}

}  // namespace dem
