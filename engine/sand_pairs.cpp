#include "sand_pairs.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <numeric>
#include <xsimd/xsimd.hpp>  // XSIMD_WITH_AVX512F and the intrinsics

#include "errors.hpp"
#include "kernels/pair_search.hpp"
#include "kernels/transpose.hpp"  // simd::add_record
#include "parallel.hpp"

namespace dem {

namespace {
// Rows [p0, p1) in order: each maximal run [pa, pb) of rows taken over as they are (kept(p)),
// possibly empty, to take_over(pa, pb), and each other row p to make(p).
template <class Kept, class TakeOver, class Make>
void over_runs(std::size_t p0, std::size_t p1, Kept&& kept, TakeOver&& take_over, Make&& make) {
  std::size_t run = p0;  // the first row of the current run
  for (std::size_t p = p0; p < p1; ++p) {
    if (kept(p)) continue;
    take_over(run, p);
    make(p);
    run = p + 1;
  }
  take_over(run, p1);
}
}  // namespace

void SandPairs::carry_history(const std::vector<std::uint32_t>& new_of_old,
                              std::vector<CarriedShear>& carried) const {
  // In pair order, in parallel: count the springs of each fixed block, then fill each block's
  // slice (the same list as a serial pass, for any thread count).
  constexpr std::size_t kBlock = 16384;
  const std::size_t np = size(), nb = block_count(np, kBlock);
  auto open = [&](std::size_t k) {
    return shear_x[k] == 0.0 && shear_y[k] == 0.0 && shear_z[k] == 0.0 &&
           (!rolling_ || (roll_x[k] == 0.0 && roll_y[k] == 0.0 && roll_z[k] == 0.0));
  };
  std::vector<std::size_t> offset(nb + 1, 0);
  for_blocks(np, kBlock, [&](std::size_t b, std::size_t k0, std::size_t k1) {
    std::size_t c = 0;
    for (std::size_t k = k0; k < k1; ++k) c += !open(k);
    offset[b + 1] = c;
  });
  std::partial_sum(offset.begin(), offset.end(), offset.begin());
  carried.resize(offset[nb]);  // the vector is reused: only growth is initialised
  for_blocks(np, kBlock, [&](std::size_t b, std::size_t k0, std::size_t k1) {
    std::size_t at = offset[b];
    for (std::size_t k = k0; k < k1; ++k) {
      if (open(k)) continue;
      const std::uint32_t a = new_of_old.empty() ? i[k] : new_of_old[i[k]];
      const std::uint32_t c = new_of_old.empty() ? j[k] : new_of_old[j[k]];
      // the pair turned round: the springs on the new first particle are the opposite ones
      const double sign = a < c ? 1.0 : -1.0;
      CarriedShear& h = carried[at++];
      h = {std::min(a, c), std::max(a, c), sign * shear_x[k], sign * shear_y[k], sign * shear_z[k]};
      if (rolling_) h.rx = sign * roll_x[k], h.ry = sign * roll_y[k], h.rz = sign * roll_z[k];
    }
  });
}

AlignedVector<double>* SandPairs::column(std::size_t c) {
  AlignedVector<double>* const columns[] = {&shear_x, &shear_y, &shear_z,
                                            &roll_x,  &roll_y,  &roll_z};
  return columns[c];
}
AlignedVector<double>* SandPairs::spare_column(std::size_t c) {
  AlignedVector<double>* const columns[] = {&spare_x_,  &spare_y_,  &spare_z_,
                                            &spare_rx_, &spare_ry_, &spare_rz_};
  return columns[c];
}

void SandPairs::set_rolling(bool on) {
  if (on == rolling_) return;
  rolling_ = on;
  for (auto* a : {&roll_x, &roll_y, &roll_z, &spare_rx_, &spare_ry_, &spare_rz_}) {
    a->clear();
    a->shrink_to_fit();
  }
  if (on)
    for (auto* a : {&roll_x, &roll_y, &roll_z}) a->assign(size(), 0.0);
}

void SandPairs::resize(std::size_t n) {
  // headroom (the list breathes by a few percent per rebuild), touched here: the re-selections
  // swap these arrays with the spare ones they write into
  const std::size_t room = n + n / 8;
  for (auto* a : {&i, &j, &route_, &spare_i_, &spare_j_}) prefault(*a, room);
  for (std::size_t c = 0; c < history_columns(); ++c)
    prefault(*column(c), room), prefault(*spare_column(c), room);
  for (auto* a : {&i, &j, &route_}) a->resize(n);
  for (std::size_t c = 0; c < history_columns(); ++c)
    column(c)->resize(n);  // zeroed in select's row pass
}

// Unsorted particles: each particle visits its 27 cells and tests their members.
std::size_t SandPairs::search_by_particle(const CellGrid& grid, const ParticleStore& s, double skin,
                                          std::size_t block) {
  const std::size_t n = s.size(), nb = block_count(n, block);
  const auto& order = grid.order();
  if (block_j_.size() < nb) block_j_.resize(nb);
  for_blocks(n, block, [&](std::size_t b, std::size_t p0, std::size_t p1) {
    auto& lj = block_j_[b];
    lj.clear();
    for (std::size_t p = p0; p < p1; ++p) {
      const double xi = s.x[p], yi = s.y[p], zi = s.z[p], ri = s.radius[p] + skin;
      const auto c = grid.coords(xi, yi, zi);
      const std::size_t row_start = lj.size();
      grid.for_each_neighbour_cell(c, [&](std::uint32_t r) {
        const std::uint32_t first = grid.begin(r), last = grid.end(r);
        if (first >= last) return;
        // branch-free append: write every candidate, advance only on a hit
        std::size_t count = lj.size();
        lj.resize(count + (last - first));
        for (std::uint32_t m = first; m < last; ++m) {
          const std::uint32_t q = order[m];
          const double ddx = s.x[q] - xi, ddy = s.y[q] - yi, ddz = s.z[q] - zi;
          const double reach = ri + s.radius[q];
          lj[count] = q;
          count += (q > p) & (ddx * ddx + ddy * ddy + ddz * ddz < reach * reach);
        }
        lj.resize(count);
      });
      // the row sorted by j: a fixed order, independent of the cell visiting order (insertion
      // sort: a row holds a handful of entries)
      for (std::size_t a = row_start + 1; a < lj.size(); ++a)
        for (std::size_t b2 = a; b2 > row_start && lj[b2 - 1] > lj[b2]; --b2)
          std::swap(lj[b2 - 1], lj[b2]);
      outer_row_[p + 1] = std::uint32_t(lj.size() - row_start);
    }
  });
  return nb;
}

// Morton-sorted particles: a cell's members are an index range. The 27-cell neighbourhood is
// copied once per cell into a contiguous buffer and every member of the cell is tested against
// it (the candidate q must be > p: the half list).
std::size_t SandPairs::search_by_cell(const CellGrid& grid, const ParticleStore& s, double skin) {
  const std::size_t cells = grid.cells(), cell_block = 256;
  const std::size_t nb = block_count(cells, cell_block);
  if (block_j_.size() < nb) block_j_.resize(nb);
  for_blocks(cells, cell_block, [&](std::size_t b, std::size_t r0, std::size_t r1) {
    auto& lj = block_j_[b];
    lj.clear();
    thread_local ScratchVector<std::uint32_t> cq;
    thread_local ScratchVector<double> cx_, cy_, cz_, cr_;
    for (std::size_t r = r0; r < r1; ++r) {
      const std::uint32_t p0 = grid.begin(std::uint32_t(r)), p1 = grid.end(std::uint32_t(r));
      if (p0 == p1) continue;
      const auto c = grid.coords_of_rank(std::uint32_t(r));
      // the neighbourhood's members above p0, as index ranges, copied once
      std::array<std::pair<std::uint32_t, std::uint32_t>, 27> ranges;
      std::size_t nr = 0, nc = 0;
      grid.for_each_neighbour_cell(c, [&](std::uint32_t rr) {
        const std::uint32_t first = std::max(grid.begin(rr), p0 + 1), last = grid.end(rr);
        if (first < last) ranges[nr++] = {first, last}, nc += last - first;
      });
      for (auto* v : {&cx_, &cy_, &cz_, &cr_})
        if (v->size() < nc) v->resize(nc);
      if (cq.size() < nc) cq.resize(nc);
      for (std::size_t a = 0, at = 0; a < nr; ++a)
        for (std::uint32_t q = ranges[a].first; q < ranges[a].second; ++q, ++at) {
          cq[at] = q, cx_[at] = s.x[q], cy_[at] = s.y[q], cz_[at] = s.z[q];
          cr_[at] = s.radius[q] + skin;
        }
      for (std::uint32_t p = p0; p < p1; ++p) {
        const double xi = s.x[p], yi = s.y[p], zi = s.z[p], ri = s.radius[p];
        const std::size_t row_start = lj.size();
        lj.resize(row_start + nc);
        const std::size_t count =
            row_start +
            append_within_reach({cq.data(), cx_.data(), cy_.data(), cz_.data(), cr_.data(), nc}, p,
                                {xi, yi, zi}, ri, lj.data() + row_start);
        lj.resize(count);
        for (std::size_t a = row_start + 1; a < count; ++a)  // row sorted by j (insertion sort)
          for (std::size_t b2 = a; b2 > row_start && lj[b2 - 1] > lj[b2]; --b2)
            std::swap(lj[b2 - 1], lj[b2]);
        outer_row_[p + 1] = std::uint32_t(count - row_start);
      }
    }
  });
  return nb;
}

void SandPairs::build(const CellGrid& grid, const ParticleStore& s, double skin,
                      const InnerSelection& sel, const std::vector<CarriedShear>& history) {
  const std::size_t n = s.size(), block = sel.block;
  outer_row_.assign(n + 1, 0);
  const std::size_t nb =
      grid.is_sorted() ? search_by_cell(grid, s, skin) : search_by_particle(grid, s, skin, block);
  offset_.assign(nb + 1, 0);
  for (std::size_t b = 0; b < nb; ++b) offset_[b + 1] = offset_[b] + block_j_[b].size();
  // what a partial rebuild's outer rows are written into too (per block, then the whole list)
  const std::size_t room = offset_[nb] + offset_[nb] / 8;
  prefault(outer_j_, room), prefault(fresh_j_, room), prefault(flag_counts_, room);
  const std::size_t blocks = block_count(n, block);
  for (auto* v : {&fresh_row_, &inner_row_, &added_row_}) prefault(*v, n + 1);
  if (block_outer_.size() < blocks) block_outer_.resize(blocks);
  for (auto& row : block_outer_) prefault(row, 2 * room / blocks);
  outer_j_.resize(offset_[nb]);
  for_blocks(nb, 1, [&](std::size_t b, std::size_t, std::size_t) {
    std::copy(block_j_[b].begin(), block_j_[b].end(),
              outer_j_.begin() + std::ptrdiff_t(offset_[b]));
  });
  std::partial_sum(outer_row_.begin(), outer_row_.end(), outer_row_.begin());
  select(sel, history);
}

namespace {
// The indices of the flagged bytes of flags[0, n), in order: eight bytes read at a time, so the
// few flagged among many (a partial rebuild's moved grains) cost a pass of n / 8 word tests.
void list_flagged(const std::uint8_t* flags, std::size_t n, std::vector<std::uint32_t>& list) {
  list.clear();
  std::size_t p = 0;
  for (; p + 8 <= n; p += 8) {
    std::uint64_t word;
    std::memcpy(&word, flags + p, sizeof word);
    if (word == 0) continue;
    for (std::size_t q = p; q < p + 8; ++q)
      if (flags[q] != 0) list.push_back(std::uint32_t(q));
  }
  for (; p < n; ++p)
    if (flags[p] != 0) list.push_back(std::uint32_t(p));
}
}  // namespace

void SandPairs::refresh(const CellGrid& grid, const ListedCentres& at, const std::uint8_t* moved,
                        double skin, const InnerSelection& sel) {
  const std::size_t n = sel.n, block = sel.block, nb = block_count(n, block);
  const auto& order = grid.order();
  // 1. The moved particles searched again: each pair once, as (row, column) = (min, max); a
  // pair of two moved particles is taken by the search of the smaller index. They cluster
  // where the bed is disturbed (a few blocks), so they are searched in chunks of their own.
  list_flagged(moved, n, moved_list_);
  constexpr std::size_t kChunk = 32;
  const std::size_t chunks = block_count(moved_list_.size(), kChunk);
  if (chunk_found_.size() < chunks) chunk_found_.resize(chunks);
  for_blocks(moved_list_.size(), kChunk, [&](std::size_t c, std::size_t m0, std::size_t m1) {
    auto& found = chunk_found_[c];
    found.clear();
    for (std::size_t m = m0; m < m1; ++m) {
      const std::uint32_t p = moved_list_[m];
      const double xp = at.x[p], yp = at.y[p], zp = at.z[p], rp = at.radius[p] + skin;
      grid.for_each_neighbour_cell(grid.coords(xp, yp, zp), [&](std::uint32_t r) {
        for (std::uint32_t g = grid.begin(r); g < grid.end(r); ++g) {
          const std::uint32_t q = order[g];
          if (q == p || (moved[q] != 0 && q < p)) continue;
          const double dx = at.x[q] - xp, dy = at.y[q] - yp, dz = at.z[q] - zp;
          const double reach = rp + at.radius[q];
          if (dx * dx + dy * dy + dz * dz < reach * reach)
            found.emplace_back(std::min(p, q), std::max(p, q));
        }
      });
    }
  });
  // 2. The found pairs by row (a counting sort in chunk order; each row sorted by j below).
  added_row_.assign(n + 1, 0);
  for (std::size_t c = 0; c < chunks; ++c)
    for (const auto& [row, col] : chunk_found_[c]) ++added_row_[row + 1];
  std::partial_sum(added_row_.begin(), added_row_.end(), added_row_.begin());
  added_j_.resize(added_row_[n]);
  fill_.assign(added_row_.begin(), added_row_.end() - 1);
  for (std::size_t c = 0; c < chunks; ++c)
    for (const auto& [row, col] : chunk_found_[c]) added_j_[fill_[row]++] = col;
  // 3. The rows that change: a moved particle's, one that found a pair, one that lists a moved
  // partner. Their new rows (the pairs kept, of no moved partner, merged with those found) are
  // made in the block's scratch; the others are taken over as they are. The rows to select
  // again: a renewed particle's, and one that lists a renewed partner (the moved ones are among
  // them: their rows change), or every row.
  const bool marked = flag_partners(sel, moved);
  row_changed_.resize(n);
  fresh_row_.assign(n + 1, 0);
  if (block_outer_.size() < nb) block_outer_.resize(nb);
  for_blocks(n, block, [&](std::size_t b, std::size_t p0, std::size_t p1) {
    for (std::size_t p = p0; p < p1; ++p)
      row_changed_[p] = moved[p] != 0 || added_row_[p + 1] > added_row_[p] ||
                        (partner_flags_[p] & kMovedPartner) != 0;
    auto& scratch = block_outer_[b];
    scratch.clear();
    for (std::size_t p = p0; p < p1; ++p) {
      if (row_changed_[p] == 0) {
        fresh_row_[p + 1] = outer_row_[p + 1] - outer_row_[p];
        continue;
      }
      const auto first = added_j_.begin() + std::ptrdiff_t(added_row_[p]);
      const auto last = added_j_.begin() + std::ptrdiff_t(added_row_[p + 1]);
      std::sort(first, last);
      const std::size_t start = scratch.size();
      scratch.resize(start + (outer_row_[p + 1] - outer_row_[p]) + std::size_t(last - first));
      std::size_t a = moved[p] == 0 ? outer_row_[p] : outer_row_[p + 1], at_k = start;
      std::size_t c = added_row_[p];
      const std::size_t a_end = outer_row_[p + 1], c_end = added_row_[p + 1];
      while (true) {
        while (a < a_end && moved[outer_j_[a]] != 0) ++a;  // a moved partner: searched again
        if (a == a_end && c == c_end) break;
        if (c == c_end || (a < a_end && outer_j_[a] < added_j_[c]))
          scratch[at_k++] = outer_j_[a++];
        else
          scratch[at_k++] = added_j_[c++];
      }
      scratch.resize(at_k);
      fresh_row_[p + 1] = std::uint32_t(at_k - start);
    }
  });
  std::partial_sum(fresh_row_.begin(), fresh_row_.end(), fresh_row_.begin());
  prefault(fresh_j_, fresh_row_[n] + fresh_row_[n] / 8);
  fresh_j_.resize(fresh_row_[n]);
  for_blocks(n, block, [&](std::size_t b, std::size_t p0, std::size_t p1) {
    const std::uint32_t* from = block_outer_[b].data();
    over_runs(
        p0, p1, [&](std::size_t p) { return row_changed_[p] == 0; },
        [&](std::size_t pa, std::size_t pb) {
          std::copy(outer_j_.begin() + std::ptrdiff_t(outer_row_[pa]),
                    outer_j_.begin() + std::ptrdiff_t(outer_row_[pb]),
                    fresh_j_.begin() + std::ptrdiff_t(fresh_row_[pa]));
        },
        [&](std::size_t p) {
          const std::size_t len = fresh_row_[p + 1] - fresh_row_[p];
          std::copy(from, from + len, fresh_j_.begin() + std::ptrdiff_t(fresh_row_[p]));
          from += len;
        });
  });
  outer_row_.swap(fresh_row_);
  outer_j_.swap(fresh_j_);
  reselect_from(sel, row_changed_.data(), marked);
}

void SandPairs::reselect(const InnerSelection& sel) {
  reselect_from(sel, nullptr, flag_partners(sel, nullptr));
}

bool SandPairs::flag_partners(const InnerSelection& sel, const std::uint8_t* moved) {
  const std::size_t n = sel.n;
  const std::uint8_t* renewed = sel.renewed;
  // many renewed (a creeping bed): selecting every row costs no more than finding the rows
  bool marked = renewed != nullptr && row_.size() == n + 1 &&
                std::size_t(std::count(renewed, renewed + n, std::uint8_t(1))) <= n / 16;
  if (!marked) renewed = nullptr;
  if (moved == nullptr && renewed == nullptr) {
    partner_flags_.assign(n, 0);
    return marked;
  }
  // the flags each particle gives the rows that list it
  carried_flags_.resize(n);
  partner_flags_.resize(n);
  for_blocks(n, sel.block, [&](std::size_t, std::size_t p0, std::size_t p1) {
    for (std::size_t p = p0; p < p1; ++p) {
      const bool m = moved != nullptr && moved[p] != 0, r = renewed != nullptr && renewed[p] != 0;
      carried_flags_[p] = std::uint8_t((m ? kMovedPartner : 0) | (r ? kRenewedPartner : 0));
      partner_flags_[p] = r ? kRenewedPartner : 0;
    }
  });
  // each row takes the flags of the partners it lists, without a loop per row (rows of 0 to
  // ~20 partners mispredict its exit once a row): per block, one flat pass counts each flag
  // over the pairs before each pair, and a row has a flag where its end's count passes its
  // start's. One 32-bit word holds both counts: the moved one in the low half (it may carry
  // into the high half over a block, but a row's difference, mod 2^32, is its own counts), the
  // renewed one in the high half; a row's own counts stay below 2^16 (its length, ~20).
  static_assert(kMovedPartner == 1 && kRenewedPartner == 2);
  const std::uint8_t* carried = carried_flags_.data();
  flag_counts_.resize(outer_j_.size());
  for_blocks(n, sel.block, [&](std::size_t, std::size_t p0, std::size_t p1) {
    const std::size_t k0 = outer_row_[p0], k1 = outer_row_[p1];
    std::uint32_t* before = flag_counts_.data();
    std::uint32_t total = 0;
    for (std::size_t k = k0; k < k1; ++k) {
      const std::uint32_t f = carried[outer_j_[k]];
      before[k] = total;
      total += (f & 1u) | ((f & 2u) << 15);
    }
    auto count = [&](std::size_t k) { return k == k1 ? total : before[k]; };
    for (std::size_t p = p0; p < p1; ++p) {
      const std::uint32_t d = count(outer_row_[p + 1]) - count(outer_row_[p]);
      partner_flags_[p] |= std::uint8_t(((d & 0xFFFFu) != 0 ? kMovedPartner : 0) |
                                        ((d >> 16) != 0 ? kRenewedPartner : 0));
    }
  });
  return marked;
}

// The inner rows into each block's scratch (block_j_), row lengths into lengths[p + 1]: the
// outer pairs with d < ri + rj + inner_skin at the reference centres, and every outer pair of a
// particle in keep_all. A row that would be selected as it is (row_kept_[p]: an unchanged
// outer row, neither p nor a partner renewed) is not tested and not written to the scratch.
void SandPairs::select_rows(const InnerSelection& sel, const std::uint8_t* changed, bool marked,
                            std::vector<std::uint32_t>& lengths) {
  const std::size_t n = sel.n, nb = block_count(n, sel.block);
  const ListedCentres& s = sel.at;
  const std::uint8_t* keep_all = sel.keep_all;
  lengths.assign(n + 1, 0);
  row_kept_.resize(n);
  if (block_j_.size() < nb) block_j_.resize(nb);
  for_blocks(n, sel.block, [&](std::size_t b, std::size_t p0, std::size_t p1) {
    auto& lj = block_j_[b];
    lj.clear();
    for (std::size_t p = p0; p < p1; ++p) {
      row_kept_[p] = marked && (partner_flags_[p] & kRenewedPartner) == 0 &&
                     (changed == nullptr || changed[p] == 0);
      if (row_kept_[p] != 0) {
        lengths[p + 1] = row_[p + 1] - row_[p];
        continue;
      }
      const std::uint32_t *first = outer_j_.data() + outer_row_[p],
                          *last = outer_j_.data() + outer_row_[p + 1];
      const double xi = s.x[p], yi = s.y[p], zi = s.z[p], ri = s.radius[p] + sel.inner_skin;
      const bool all_p = keep_all != nullptr && keep_all[p] != 0;
      const std::size_t start = lj.size();
      lj.resize(start + std::size_t(last - first));
      std::size_t count = start;
      for (const std::uint32_t* at = first; at != last; ++at) {  // branch-free append
        const std::uint32_t q = *at;
        const double dx = s.x[q] - xi, dy = s.y[q] - yi, dz = s.z[q] - zi, reach = ri + s.radius[q];
        lj[count] = q;
        const bool keep = all_p || (keep_all != nullptr && keep_all[q] != 0);
        count += keep | (dx * dx + dy * dy + dz * dz < reach * reach);
      }
      lj.resize(count);
      lengths[p + 1] = std::uint32_t(count - start);
    }
  });
}

void SandPairs::reselect_from(const InnerSelection& sel, const std::uint8_t* changed, bool marked) {
  const std::size_t n = sel.n, block = sel.block, nb = block_count(n, block);
  std::vector<std::uint32_t>& new_row = inner_row_;
  select_rows(sel, changed, marked, new_row);
  std::partial_sum(new_row.begin(), new_row.end(), new_row.begin());
  const std::size_t np = new_row[n];
  if (np >= kLocal) throw Error("sand pairs: more than 2^32 - 1 pairs in the list");
  for (auto* a : {&spare_i_, &spare_j_, &route_}) prefault(*a, np + np / 8);
  for (std::size_t c = 0; c < history_columns(); ++c) prefault(*spare_column(c), np + np / 8);
  spare_i_.resize(np), spare_j_.resize(np), route_.resize(np);
  for (std::size_t c = 0; c < history_columns(); ++c) spare_column(c)->resize(np);
  const bool same_blocks = block_ == block;  // the old crossing pairs are this block's too
  block_ = block;
  if (block_cross_.size() < nb) block_cross_.resize(nb);
  if (block_cross_before_.size() < nb) block_cross_before_.resize(nb);
  // Each new row written with its springs: the old row is sorted by j too, so one walk along
  // it finds every pair that stays (a pair that leaves is open: its spring is zero).
  for_blocks(n, block, [&](std::size_t b, std::size_t p0, std::size_t p1) {
    auto& cross = block_cross_[b];
    auto& cross_before = block_cross_before_[b];
    cross_before.swap(cross);
    cross.clear();
    std::size_t from = 0, seen = 0;  // in the block's scratch; in cross_before
    auto take_over = [&](std::size_t pa, std::size_t pb) {  // kept rows [pa, pb), as they are
      const auto o0 = std::ptrdiff_t(row_[pa]), o1 = std::ptrdiff_t(row_[pb]);
      const auto k0 = std::ptrdiff_t(new_row[pa]);
      std::copy(i.begin() + o0, i.begin() + o1, spare_i_.begin() + k0);
      std::copy(j.begin() + o0, j.begin() + o1, spare_j_.begin() + k0);
      std::copy(shear_x.begin() + o0, shear_x.begin() + o1, spare_x_.begin() + k0);
      std::copy(shear_y.begin() + o0, shear_y.begin() + o1, spare_y_.begin() + k0);
      std::copy(shear_z.begin() + o0, shear_z.begin() + o1, spare_z_.begin() + k0);
      if (rolling_) {
        std::copy(roll_x.begin() + o0, roll_x.begin() + o1, spare_rx_.begin() + k0);
        std::copy(roll_y.begin() + o0, roll_y.begin() + o1, spare_ry_.begin() + k0);
        std::copy(roll_z.begin() + o0, roll_z.begin() + o1, spare_rz_.begin() + k0);
      }
      std::fill(route_.begin() + k0, route_.begin() + k0 + (o1 - o0), kLocal);
      if (same_blocks) {  // their crossing pairs, moved along with them
        while (seen < cross_before.size() && cross_before[seen] < o0) ++seen;
        for (; seen < cross_before.size() && cross_before[seen] < o1; ++seen)
          cross.push_back(std::uint32_t(cross_before[seen] - o0 + k0));
      } else {
        for (std::size_t k = std::size_t(k0); k < std::size_t(k0 + o1 - o0); ++k)
          if (spare_j_[k] >= p1) cross.push_back(std::uint32_t(k));
      }
    };
    auto make = [&](std::size_t p) {
      std::size_t old = row_[p];
      const std::size_t old_end = row_[p + 1];
      for (std::size_t k = new_row[p]; k < new_row[p + 1]; ++k) {
        const std::uint32_t q = block_j_[b][from++];
        while (old < old_end && j[old] < q) ++old;
        const bool kept = old < old_end && j[old] == q;
        spare_i_[k] = std::uint32_t(p), spare_j_[k] = q;
        spare_x_[k] = kept ? shear_x[old] : 0.0;
        spare_y_[k] = kept ? shear_y[old] : 0.0;
        spare_z_[k] = kept ? shear_z[old] : 0.0;
        if (rolling_) {
          spare_rx_[k] = kept ? roll_x[old] : 0.0;
          spare_ry_[k] = kept ? roll_y[old] : 0.0;
          spare_rz_[k] = kept ? roll_z[old] : 0.0;
        }
        route_[k] = kLocal;
        if (q >= p1) cross.push_back(std::uint32_t(k));
      }
    };
    over_runs(
        p0, p1, [&](std::size_t p) { return row_kept_[p] != 0; }, take_over, make);
  });
  i.swap(spare_i_), j.swap(spare_j_);
  for (std::size_t c = 0; c < history_columns(); ++c) column(c)->swap(*spare_column(c));
  row_.swap(new_row);
  assign_slots(n, nb);
}

void SandPairs::select(const InnerSelection& sel, const std::vector<CarriedShear>& history) {
  const std::size_t n = sel.n, block = sel.block, nb = block_count(n, block);
  select_rows(sel, nullptr, false, row_);  // every row (row_ is being made: none to keep)
  offset_.assign(nb + 1, 0);
  for (std::size_t b = 0; b < nb; ++b) offset_[b + 1] = offset_[b] + block_j_[b].size();
  resize(offset_[nb]);
  for_blocks(nb, 1, [&](std::size_t b, std::size_t, std::size_t) {
    std::copy(block_j_[b].begin(),
              block_j_[b].begin() + std::ptrdiff_t(offset_[b + 1] - offset_[b]),
              j.begin() + std::ptrdiff_t(offset_[b]));
  });
  // Rows (pairs where p is i): the row lengths were recorded in row_ during the search.
  // Routes: what a pair does to j is added in the kernel when j is in i's block (the task that
  // owns i owns j; j > i, so j is in it when j < p1), else written to a slot of j's, each
  // particle's slots in pair order. The blocks here are those the kernel runs on.
  const std::size_t np = size();
  if (np >= kLocal) throw Error("sand pairs: more than 2^32 - 1 pairs in the list");
  block_ = block;
  std::partial_sum(row_.begin(), row_.end(), row_.begin());
  if (block_cross_.size() < nb) block_cross_.resize(nb);
  for_blocks(n, block, [&](std::size_t b, std::size_t p0, std::size_t p1) {
    auto& cross = block_cross_[b];
    cross.clear();
    for (std::size_t p = p0; p < p1; ++p)
      for (std::size_t k = row_[p]; k < row_[p + 1]; ++k) {
        i[k] = std::uint32_t(p);
        shear_x[k] = shear_y[k] = shear_z[k] = 0.0;  // the carried springs are restored below
        if (rolling_) roll_x[k] = roll_y[k] = roll_z[k] = 0.0;
        route_[k] = kLocal;
        if (j[k] >= p1) cross.push_back(std::uint32_t(k));
      }
  });
  assign_slots(n, nb);

  // Restore the carried shear springs: look each one up in its row.
  for_blocks(history.size(), 4096, [&](std::size_t, std::size_t h0, std::size_t h1) {
    for (std::size_t h = h0; h < h1; ++h) {
      const CarriedShear& c = history[h];
      const auto first = j.begin() + std::ptrdiff_t(row_[c.a]);
      const auto last = j.begin() + std::ptrdiff_t(row_[c.a + 1]);
      const auto it = std::lower_bound(first, last, c.b);
      if (it == last || *it != c.b) continue;  // moved apart beyond the skin: contact is open
      const std::size_t k = std::size_t(it - j.begin());
      shear_x[k] = c.sx, shear_y[k] = c.sy, shear_z[k] = c.sz;
      if (rolling_) roll_x[k] = c.rx, roll_y[k] = c.ry, roll_z[k] = c.rz;
    }
  });
}

// The slots, over the crossing pairs only: particle q's slots are [slot_[q], slot_[q + 1]), in
// pair order (block by block). The buffers take a list that grows by a few pairs without
// fresh pages.
void SandPairs::assign_slots(std::size_t n, std::size_t nb) {
  slot_.assign(n + 1, 0);
  for (std::size_t b = 0; b < nb; ++b)
    for (const std::uint32_t k : block_cross_[b]) ++slot_[j[k] + 1];
  std::partial_sum(slot_.begin(), slot_.end(), slot_.begin());
  fill_.assign(slot_.begin(), slot_.end() - 1);
  const std::size_t slots = slot_.back();
  prefault(slot_owner_, slots + slots / 8);
  prefault(out, kOutStride * (slots + slots / 8));
  slot_owner_.resize(slots);
  reach_.resize(nb);
  for (std::size_t b = 0; b < nb; ++b) reach_[b] = std::uint32_t(b);
  for (std::size_t b = 0; b < nb; ++b)
    for (const std::uint32_t k : block_cross_[b]) {
      slot_owner_[route_[k] = fill_[j[k]]++] = j[k];
      std::uint32_t& reach = reach_[j[k] / block_];
      reach = std::min(reach, std::uint32_t(b));
    }
  sums.resize(kOutStride * n);     // no zero fill: each block's run clears its own sums
  out.resize(kOutStride * slots);  // no zero fill: the kernel writes every slot it routes to
}

void SandPairs::clear_sums(std::size_t p0, std::size_t p1) {
  std::fill(sums.begin() + std::ptrdiff_t(kOutStride * p0),
            sums.begin() + std::ptrdiff_t(kOutStride * p1), 0.0);
}

void SandPairs::fold_slots(std::size_t p0, std::size_t p1) {
  const std::size_t first = slot_[p0], last = slot_[p1];
  for (std::size_t q = first; q < last; ++q) {  // sum += slot, but the largest g/2
    double* sum = sums.data() + kOutStride * slot_owner_[q];
    const double* rec = out.data() + kOutStride * q;
#if XSIMD_WITH_AVX512F
    simd::add_record(sum, _mm512_load_pd(rec));
#else
    add_record(sum, rec);
#endif
  }
}

std::size_t SandPairs::contacts(const ParticleStore& s) const {
  std::size_t c = 0;
  for (std::size_t k = 0; k < size(); ++k) {  // g = ri + rj - d, as the kernels compute it
    const double dx = s.x[j[k]] - s.x[i[k]], dy = s.y[j[k]] - s.y[i[k]], dz = s.z[j[k]] - s.z[i[k]];
    const double d = std::max(std::sqrt(dx * dx + dy * dy + dz * dz), 1e-300);
    c += s.radius[i[k]] + s.radius[j[k]] - d > 0.0;
  }
  return c;
}

PairArrays SandPairs::arrays() {
  PairArrays a{size(),         i.data(),    j.data(),   shear_x.data(), shear_y.data(),
               shear_z.data(), sums.data(), out.data(), route_.data()};
  if (rolling_) a.roll_x = roll_x.data(), a.roll_y = roll_y.data(), a.roll_z = roll_z.data();
  return a;
}

}  // namespace dem
