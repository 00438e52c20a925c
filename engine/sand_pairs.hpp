#pragma once
// The sand-sand pair lists, two levels (as GROMACS' dynamic pruning):
// - the outer Verlet list: candidates with d < ri + rj + skin, found in the cell grid at a
//   rebuild (when a particle has moved half the skin);
// - the inner list the kernel runs on: the outer pairs with d < ri + rj + inner_skin between
//   the particles' reference centres, re-selected from the outer list when a particle has moved
//   half the inner skin from its own; only the particles that drifted are given new references,
//   and only the rows they touch are selected again (the others are taken over as they are:
//   same references, same result). Every contact is in it, so the physics is that of the outer
//   list, bitwise.
// The inner list is flat (i < j, i ascending, so the pairs of each i form a row), with the shear
// history and each pair's route; each particle block's rows lie in a room of their own with
// some slack at its end, so that a re-selection rewrites only the blocks whose rows change, in
// place, and moves nothing else (all blocks are laid out again only when one outgrows its room);
// a pair's route: the kernel, run per particle block, adds what a pair does to i
// (always in the block) and to j into the particles' sums when j is in the same block, and
// writes j's record to a slot of its own otherwise; the gather folds each particle's slots (in
// pair order) into its sum. The order of every sum is fixed by the list and the block size, so
// forces do not depend on the thread count.
#include <algorithm>
#include <cstdint>
#include <utility>
#include <vector>
#include <xsimd/xsimd.hpp>  // XSIMD_WITH_AVX512F and the intrinsics

#include "aligned.hpp"
#include "cell_grid.hpp"
#include "kernels/views.hpp"
#include "particle_store.hpp"

namespace dem {

struct CarriedShear {             // a contact's history across a rebuild, in the NEW indices
  std::uint32_t a, b;             // a < b
  double sx, sy, sz;              // shear spring on a
  double rx = 0, ry = 0, rz = 0;  // rolling spring on a (with rolling resistance)
};

// What the inner list is selected by: the outer pairs with |a - b| < ra + rb + inner_skin between
// the reference centres `at` (where the particles were at their last selection), and every
// outer pair of a particle flagged in keep_all (may be null). renewed (may be null: all of
// them): the particles whose reference centre or flag changed since the last selection; a row
// with none of them among its particle and partners, and an unchanged outer row, would be
// selected as it was, so it is taken over as it is (no distance tests).
struct InnerSelection {
  ListedCentres at;
  std::size_t n;  // particles
  double inner_skin;
  const std::uint8_t* keep_all;
  const std::uint8_t* renewed;
  std::size_t block;  // the kernel's particle block (the routes are made for it)
};

class SandPairs {
 public:
  std::size_t size() const { return live_; }  // pairs in the list (the rooms' slack not counted)
  // The arrays' extent, the slack included: the pairs are at the indices for_each_pair visits.
  std::size_t storage() const { return i.size(); }
  // f(k) for every pair k of the list, in pair order (block by block, each block's rows in
  // order), the rooms' slack skipped.
  template <class F>
  void for_each_pair(F&& f) const {
    for (std::size_t b = 0; b + 1 < room_.size(); ++b)
      for (std::size_t k = room_[b]; k < end_[b]; ++k) f(k);
  }
  // Whether the pairs carry rolling springs (roll_*): on where a pair resists rolling. Turned
  // on, every pair's is zero; off, they are dropped.
  void set_rolling(bool on);
  bool rolling() const { return rolling_; }

  // History of every closed-or-open pair with a non-zero spring, mapped to new indices
  // through new_of_old (the inverse of the re-ordering; empty: the order is unchanged).
  void carry_history(const std::vector<std::uint32_t>& new_of_old,
                     std::vector<CarriedShear>& carried) const;

  // Rebuilds the outer list from the binned grid (d < ri + rj + skin), then selects the inner
  // (every row: sel.renewed is ignored).
  void build(const CellGrid& grid, const ParticleStore& s, double skin, const InnerSelection& sel,
             const std::vector<CarriedShear>& history);
  // Partial rebuild: the outer pairs of every moved particle are dropped and searched again in
  // `grid` (binned at the listed centres `at`, which are the current positions of the moved
  // particles), the pairs of two unmoved particles kept, so that the outer list is what a
  // search at the listed centres would give (every pair with listed distance < ri + rj + skin,
  // each row sorted by j); then the inner list is re-selected (reselect; the moved particles
  // must be among sel.renewed, if given).
  void refresh(const CellGrid& grid, const ListedCentres& at, const std::uint8_t* moved,
               double skin, const InnerSelection& sel);
  // select() for a list in the same particle order: the springs are taken over from the old
  // inner list row by row (no history carried out and looked up), and only the rows that
  // sel.renewed touches are selected again.
  void reselect(const InnerSelection& sel);
  // Selects the inner list from the outer one (every row), the carried springs looked up.
  void select(const InnerSelection& sel, const std::vector<CarriedShear>& history);
  std::size_t candidate_count() const { return outer_live_; }
  // f(p, q) for every outer pair (candidate), row by row (p ascending, q ascending in a row).
  template <class F>
  void for_each_candidate(F&& f) const {
    for (std::size_t p = 0; p + 1 < outer_row_.size(); ++p)
      for (std::size_t k = outer_row_[p], e = outer_row_end(p); k < e; ++k) f(p, outer_j_[k]);
  }
  // Rows the last re-selection took over as they were (not selected again).
  std::size_t rows_taken_over() const {
    return std::size_t(std::count(row_kept_.begin(), row_kept_.end(), std::uint8_t(1)));
  }

  PairArrays arrays();
  // Particle p's row: pairs [row_begin(p), row_end(p)).
  std::size_t row_begin(std::size_t p) const { return row_[p]; }
  std::size_t row_end(std::size_t p) const {
    const std::size_t b = p / block_;
    return p + 1 == std::min(row_.size() - 1, (b + 1) * block_) ? end_[b] : row_[p + 1];
  }
  // The particle blocks the routes were made for (the kernel's task unit): block b's pairs are
  // [block_begin(b), block_end(b)), the rows of particles [b * block(), (b + 1) * block()).
  std::size_t block() const { return block_; }
  std::size_t block_begin(std::size_t b) const { return room_[b]; }
  std::size_t block_end(std::size_t b) const { return end_[b]; }
  // Pair k's record for j goes into j's sum (kLocal) or to slot route(k); particle p's slots
  // are [slot_begin(p), slot_begin(p + 1)), in pair order.
  std::uint32_t route(std::size_t k) const { return route_[k]; }
  std::size_t slot_begin(std::size_t p) const { return slot_[p]; }
  std::size_t slot_count() const { return slot_.empty() ? 0 : slot_.back(); }
  const double* slot_record(std::size_t slot) const { return out.data() + kOutStride * slot; }
  const double* sum_record(std::size_t p) const { return sums.data() + kOutStride * p; }
  // Zeroes the sums of particles [p0, p1) (before their block's kernel run).
  void clear_sums(std::size_t p0, std::size_t p1);
  // Adds the slots of particles [p0, p1) into their sums, each particle's in order (one flat
  // pass over the slots, no loop per particle): after it, sum_record(p) is everything p's pairs
  // did to it. Run once per evaluation, after the kernel has run on the blocks that reach
  // [p0, p1) (block_reach; a pair's j is above its i: no later block writes these slots).
  void fold_slots(std::size_t p0, std::size_t p1);
  std::uint32_t slot_owner(std::size_t slot) const { return slot_owner_[slot]; }
  // Per block b (of block()), the lowest block with a pair whose j is in b (b itself where none
  // is below): the kernel runs whose results b's sums need, and that read b's particles.
  const std::uint32_t* block_reach() const { return reach_.data(); }
  // Pairs in contact (g > 0) at the particles' current positions.
  std::size_t contacts(const ParticleStore& s) const;

  AlignedVector<std::uint32_t> i, j;
  AlignedVector<double> shear_x, shear_y, shear_z;
  AlignedVector<double> roll_x, roll_y, roll_z;  // rolling springs on i, N m (empty: off)
  AlignedVector<double> sums;  // one record of kOutStride doubles per particle (views.hpp)
  AlignedVector<double> out;   // the slots: one record per pair whose j is in another block

 private:
  void resize(std::size_t n);
  // The rooms for blocks of used[b] pairs (each with its slack), into room_; end_ = the used
  // ends. Returns the arrays' extent.
  std::size_t lay_out_rooms(const std::vector<std::uint32_t>& used);
  void assign_slots(std::size_t n, std::size_t nb);  // routes_ of the crossing pairs, slot_
  // reselect() after the outer rows flagged in `changed` (may be null: none) were made anew;
  // marked: partner_flags_ tell the rows with a renewed partner (false: every row selected)
  void select_rows(const InnerSelection& sel, const std::uint8_t* changed, bool marked,
                   std::vector<std::uint32_t>& lengths);
  void reselect_from(const InnerSelection& sel, const std::uint8_t* changed, bool marked);
  struct Columns {  // where a block's pairs are written
    std::uint32_t *i, *j;
    double *sx, *sy, *sz, *rx = nullptr, *ry = nullptr, *rz = nullptr;
  };
  Columns columns();
  Columns spare_columns();
  struct OldBlock;
  std::size_t write_rows(std::size_t pa, std::size_t pb, const OldBlock& old,
                         const std::uint32_t*& from, std::size_t begin, Columns to);
  void finish_block(std::size_t b, std::size_t p1, std::size_t k0, std::size_t k1);
  void rewrite_in_place(std::size_t b, std::size_t p0, std::size_t p1);
  std::size_t search_by_cell(const CellGrid& grid, const ParticleStore& s, double skin);
  std::size_t search_by_particle(const CellGrid& grid, const ParticleStore& s, double skin,
                                 std::size_t block);
  // row_[p]: where particle p's row begins (it ends where the next row of its block begins, or
  // at its block's end_); slot_: CSR of the slots; fill cursors
  std::vector<std::uint32_t> row_, slot_, fill_;
  // block b's room: pairs [room_[b], room_[b + 1]), the used ones [room_[b], end_[b])
  std::vector<std::uint32_t> room_, end_, block_used_;
  std::vector<std::uint8_t> block_dirty_;  // select_rows: a row of the block is selected again
  std::vector<std::uint32_t> old_begin_;   // a new layout's copy of the old row_
  std::size_t live_ = 0;
  std::vector<std::uint8_t> row_kept_;     // select_rows: the row is the current one, as it is
  std::vector<std::uint8_t> row_changed_;  // refresh: the outer row was made anew
  // partner_flags_[p]: p's outer row lists a moved partner (moved may be null), a renewed one
  // (or p is renewed); returns false where every row is to be selected again (no sel.renewed,
  // or too many) and the renewed flags are not set
  bool flag_partners(const InnerSelection& sel, const std::uint8_t* moved);
  static constexpr std::uint8_t kMovedPartner = 1, kRenewedPartner = 2;
  std::vector<std::uint8_t> partner_flags_, carried_flags_;
  ScratchVector<std::uint32_t> flag_counts_;         // flag_partners: per pair, the flags before it
  AlignedVector<std::uint32_t> route_, slot_owner_;  // slot_owner_[slot]: the slot's particle
  std::vector<std::uint32_t> reach_;                 // block_reach()
  std::size_t block_ = 1;
  // The outer list in rooms, as the inner one: block b's (of outer_block_ particles) in
  // [outer_room_[b], outer_room_[b + 1]), the used pairs [outer_room_[b], outer_end_[b]); row p
  // begins at outer_row_[p] and ends at the next row's start or its block's end.
  std::vector<std::uint32_t> outer_row_, outer_room_, outer_end_, outer_used_;
  AlignedVector<std::uint32_t> outer_j_;
  std::size_t outer_block_ = 1, outer_live_ = 0;
  std::size_t outer_row_end(std::size_t p) const;
  void lay_out_outer(std::size_t n, std::size_t block);  // from one piece: outer_row_, fresh_j_
  // partner_blocks_: per block, a bit per block (partner_words_ words) for the blocks its rows
  // list a partner in; flag_partners reads only the blocks that reach a block with a flag
  static constexpr std::size_t kMaskedBlocks = 4096;
  std::size_t partner_words_ = 0;
  std::vector<std::uint64_t> partner_blocks_, flagged_blocks_;
  void mark_partner_blocks(std::size_t b);
  std::vector<std::uint8_t> block_changed_;  // refresh: per outer block, a row made anew
  std::vector<std::uint8_t> block_flagged_;  // flag_partners: per outer block, a flagged particle
  // per-block scratch, kept across rebuilds (fresh pages are expensive on a VM)
  std::vector<ScratchVector<std::uint32_t>> block_j_;
  std::vector<std::vector<std::uint32_t>> block_cross_;  // a block's pairs whose j is outside
  std::vector<std::size_t> offset_;
  // partial rebuild scratch: the moved particles; the pairs found per chunk of them, as (row,
  // column); their CSR by row; fresh_j_: the outer list in one piece (as a search gives it)
  // before it is laid out in rooms, at a build and where a block outgrew its room
  std::vector<std::uint32_t> moved_list_;
  std::vector<std::vector<std::pair<std::uint32_t, std::uint32_t>>> chunk_found_;
  std::vector<std::uint32_t> added_row_, added_j_, fresh_row_, inner_row_;
  std::vector<ScratchVector<std::uint32_t>> block_outer_;  // a block's new outer rows
  AlignedVector<std::uint32_t> fresh_j_, spare_i_, spare_j_;
  AlignedVector<double> spare_x_, spare_y_, spare_z_, spare_rx_, spare_ry_, spare_rz_;
  bool rolling_ = false;
  // The history columns and their spares: the shear springs', and the rolling springs' if on.
  std::size_t history_columns() const { return rolling_ ? 6 : 3; }
  AlignedVector<double>* column(std::size_t c);
  AlignedVector<double>* spare_column(std::size_t c);
};

}  // namespace dem
