#include "sand_pairs.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <numeric>
#include <xsimd/xsimd.hpp>  // XSIMD_WITH_AVX512F and the intrinsics

#include "errors.hpp"
#include "flags.hpp"
#include "kernels/pair_search.hpp"
#include "kernels/transpose.hpp"  // simd::add_record
#include "parallel.hpp"

namespace dem {

namespace {
// The block of particle p, blocks of `block` particles (a shift where it is a power of two: a
// division per pair cost more than the rest of a pass over the pairs).
struct BlockOf {
  explicit BlockOf(std::size_t particles)
      : block(particles),
        shift((particles & (particles - 1)) == 0 ? __builtin_ctzll(particles) : -1) {}
  std::size_t operator()(std::size_t p) const { return shift >= 0 ? p >> shift : p / block; }
  std::size_t block;
  int shift;
};

// A block's room for `used` pairs: the slack an eighth and `extra` pairs, in whole lines of 16
// (of the double columns), so that every room starts on a cache line.
std::size_t room_for(std::size_t used, std::size_t extra) {
  return (used + used / 8 + extra + 15) / 16 * 16;
}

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
  // In pair order, in parallel: count the springs of each particle block's pairs, then fill
  // each block's slice (the same list as a serial pass, for any thread count).
  const std::size_t nb = room_.empty() ? 0 : room_.size() - 1;
  auto open = [&](std::size_t k) {
    return shear_x[k] == 0.0 && shear_y[k] == 0.0 && shear_z[k] == 0.0 &&
           (!rolling_ || (roll_x[k] == 0.0 && roll_y[k] == 0.0 && roll_z[k] == 0.0));
  };
  std::vector<std::size_t> offset(nb + 1, 0);
  for_blocks(nb, 1, [&](std::size_t b, std::size_t, std::size_t) {
    std::size_t c = 0;
    for (std::size_t k = room_[b]; k < end_[b]; ++k) c += !open(k);
    offset[b + 1] = c;
  });
  std::partial_sum(offset.begin(), offset.end(), offset.begin());
  carried.resize(offset[nb]);  // the vector is reused: only growth is initialised
  for_blocks(nb, 1, [&](std::size_t b, std::size_t, std::size_t) {
    std::size_t at = offset[b];
    for (std::size_t k = room_[b]; k < end_[b]; ++k) {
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
    for (auto* a : {&roll_x, &roll_y, &roll_z}) a->assign(storage(), 0.0);
}

void SandPairs::resize(std::size_t n) {
  // headroom (the list breathes by a few percent per rebuild), touched here: the re-selections
  // that lay the rooms out again swap these arrays with the spare ones they write into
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
  prefault(outer_j_, room + room / 4), prefault(fresh_j_, room + room / 4),
      prefault(flag_counts_, room + room / 4);
  const std::size_t blocks = block_count(n, block);
  for (auto* v : {&fresh_row_, &inner_row_, &added_row_}) prefault(*v, n + 1);
  if (block_outer_.size() < blocks) block_outer_.resize(blocks);
  for (auto& row : block_outer_) prefault(row, 2 * room / blocks);
  fresh_j_.resize(offset_[nb]);  // the rows in one piece, then laid out in rooms
  for_blocks(nb, 1, [&](std::size_t b, std::size_t, std::size_t) {
    std::copy(block_j_[b].begin(), block_j_[b].end(),
              fresh_j_.begin() + std::ptrdiff_t(offset_[b]));
  });
  std::partial_sum(outer_row_.begin(), outer_row_.end(), outer_row_.begin());
  lay_out_outer(n, block);
  select(sel, history);
}

// The outer rows in one piece (outer_row_ its CSR, fresh_j_ its pairs) laid out in rooms of
// blocks of `block` particles, each with slack (as the inner list's): a partial rebuild
// rewrites only the blocks whose rows change.
void SandPairs::lay_out_outer(std::size_t n, std::size_t block) {
  const std::size_t nb = block_count(n, block);
  outer_block_ = block;
  outer_room_.resize(nb + 1), outer_end_.resize(nb);
  std::size_t at = 0;
  for (std::size_t b = 0; b < nb; ++b) {
    const std::size_t p0 = b * block, p1 = std::min(n, p0 + block);
    const std::size_t used = outer_row_[p1] - outer_row_[p0];
    const std::size_t room = room_for(used, 64);
    if (at + room >= kLocal) throw Error("sand pairs: more than 2^32 - 1 outer pairs");
    outer_room_[b] = std::uint32_t(at), outer_end_[b] = std::uint32_t(at + used);
    at += room;
  }
  outer_room_[nb] = std::uint32_t(at);
  outer_live_ = outer_row_[n];
  prefault(outer_j_, at + at / 8);
  outer_j_.resize(at);
  // (the masks take nb^2 / 64 words: past kMaskedBlocks blocks every block is read)
  partner_words_ = nb <= kMaskedBlocks ? (nb + 63) / 64 : 0;
  partner_blocks_.resize(nb * partner_words_);
  for_blocks(n, block, [&](std::size_t b, std::size_t p0, std::size_t) {
    const std::size_t from = outer_row_[p0];
    std::copy(fresh_j_.begin() + std::ptrdiff_t(from),
              fresh_j_.begin() + std::ptrdiff_t(outer_end_[b] - outer_room_[b] + from),
              outer_j_.begin() + std::ptrdiff_t(outer_room_[b]));
  });
  // the row starts moved with their blocks (each block reads only its own rows' starts)
  for (std::size_t b = 0; b < nb; ++b) {
    const std::size_t p0 = b * block, p1 = std::min(n, p0 + block), from = outer_row_[p0];
    for (std::size_t p = p0; p < p1; ++p)
      outer_row_[p] = std::uint32_t(outer_row_[p] - from + outer_room_[b]);
  }
  outer_row_[n] = outer_room_[nb];
  for_blocks(n, block, [&](std::size_t b, std::size_t, std::size_t) { mark_partner_blocks(b); });
}

// partner_blocks_ of block b: the blocks of the partners its outer rows list.
void SandPairs::mark_partner_blocks(std::size_t b) {
  if (partner_words_ == 0) return;
  std::uint64_t* mask = partner_blocks_.data() + b * partner_words_;
  std::fill(mask, mask + partner_words_, 0);
  const BlockOf block_of(outer_block_);
  for (std::size_t k = outer_room_[b]; k < outer_end_[b]; ++k) {
    const std::size_t q = block_of(outer_j_[k]);
    mask[q / 64] |= std::uint64_t(1) << (q % 64);
  }
}

std::size_t SandPairs::outer_row_end(std::size_t p) const {
  const std::size_t b = p / outer_block_, n = outer_row_.size() - 1;
  return p + 1 == std::min(n, (b + 1) * outer_block_) ? outer_end_[b] : outer_row_[p + 1];
}

void SandPairs::refresh(const CellGrid& grid, const ListedCentres& at, const std::uint8_t* moved,
                        double skin, const InnerSelection& sel) {
  const std::size_t n = sel.n;
  if (outer_row_.size() != n + 1)
    throw Error("sand pairs: a partial refresh of a list built for another particle count");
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
  // partner. A block with one has all its rows made anew in its scratch (the pairs kept, of no
  // moved partner, merged with those found; lengths in fresh_row_[p + 1]) and written into its
  // room; the others stay as they are. The rows to select again: a renewed particle's, and one
  // that lists a renewed partner (the moved ones are among them: their rows change), or every
  // row.
  const bool marked = flag_partners(sel, moved);
  const std::size_t ob = outer_block_, nob = block_count(n, ob);
  row_changed_.resize(n);
  fresh_row_.resize(n + 1);
  block_changed_.assign(nob, 0);
  outer_used_.resize(nob);
  if (block_outer_.size() < nob) block_outer_.resize(nob);
  for_blocks(n, ob, [&](std::size_t b, std::size_t p0, std::size_t p1) {
    bool any = false;
    for (std::size_t p = p0; p < p1; ++p) {
      row_changed_[p] = moved[p] != 0 || added_row_[p + 1] > added_row_[p] ||
                        (partner_flags_[p] & kMovedPartner) != 0;
      any |= row_changed_[p] != 0;
    }
    block_changed_[b] = any;
    if (!any) {
      outer_used_[b] = outer_end_[b] - outer_room_[b];
      return;
    }
    auto& scratch = block_outer_[b];
    scratch.resize(outer_end_[b] - outer_room_[b] + (added_row_[p1] - added_row_[p0]));
    std::size_t at_k = 0;
    auto take_over = [&](std::size_t pa, std::size_t pb) {  // rows [pa, pb) as they are
      if (pa == pb) return;
      const std::size_t a0 = outer_row_[pa], a1 = outer_row_end(pb - 1);
      std::copy(outer_j_.begin() + std::ptrdiff_t(a0), outer_j_.begin() + std::ptrdiff_t(a1),
                scratch.begin() + std::ptrdiff_t(at_k));
      for (std::size_t p = pa; p + 1 < pb; ++p)
        fresh_row_[p + 1] = outer_row_[p + 1] - outer_row_[p];
      fresh_row_[pb] = std::uint32_t(a1 - outer_row_[pb - 1]);
      at_k += a1 - a0;
    };
    auto make = [&](std::size_t p) {
      const std::size_t start = at_k, a0 = outer_row_[p], a_end = outer_row_end(p);
      const auto first = added_j_.begin() + std::ptrdiff_t(added_row_[p]);
      const auto last = added_j_.begin() + std::ptrdiff_t(added_row_[p + 1]);
      std::sort(first, last);
      std::size_t a = moved[p] == 0 ? a0 : a_end, c = added_row_[p];
      const std::size_t c_end = added_row_[p + 1];
      while (true) {
        while (a < a_end && moved[outer_j_[a]] != 0) ++a;  // a moved partner: searched again
        if (a == a_end && c == c_end) break;
        if (c == c_end || (a < a_end && outer_j_[a] < added_j_[c]))
          scratch[at_k++] = outer_j_[a++];
        else
          scratch[at_k++] = added_j_[c++];
      }
      fresh_row_[p + 1] = std::uint32_t(at_k - start);
    };
    over_runs(
        p0, p1, [&](std::size_t p) { return row_changed_[p] == 0; }, take_over, make);
    scratch.resize(at_k);
    outer_used_[b] = std::uint32_t(at_k);
  });
  bool fits = true;  // (the rooms are those of these blocks: the particle count is checked)
  for (std::size_t b = 0; fits && b < nob; ++b)
    fits = outer_used_[b] <= outer_room_[b + 1] - outer_room_[b];
  if (fits) {  // each changed block into its own room
    for_blocks(n, ob, [&](std::size_t b, std::size_t p0, std::size_t p1) {
      if (block_changed_[b] == 0) return;
      std::copy(block_outer_[b].begin(), block_outer_[b].end(),
                outer_j_.begin() + std::ptrdiff_t(outer_room_[b]));
      std::size_t k = outer_room_[b];
      for (std::size_t p = p0; p < p1; ++p)
        outer_row_[p] = std::uint32_t(k), k += fresh_row_[p + 1];
      outer_end_[b] = std::uint32_t(k);
      mark_partner_blocks(b);
    });
    outer_live_ = std::accumulate(outer_used_.begin(), outer_used_.end(), std::size_t(0));
  } else {  // every block into one piece (as a search gives it), then laid out in new rooms
    for_blocks(n, ob, [&](std::size_t b, std::size_t p0, std::size_t p1) {
      if (block_changed_[b] != 0) return;
      for (std::size_t p = p0; p < p1; ++p)
        fresh_row_[p + 1] = std::uint32_t(outer_row_end(p) - outer_row_[p]);
    });
    fresh_row_[0] = 0;
    std::partial_sum(fresh_row_.begin(), fresh_row_.end(), fresh_row_.begin());
    fresh_j_.resize(fresh_row_[n]);
    for_blocks(n, ob, [&](std::size_t b, std::size_t p0, std::size_t) {
      const auto to = fresh_j_.begin() + std::ptrdiff_t(fresh_row_[p0]);
      if (block_changed_[b] != 0)
        std::copy(block_outer_[b].begin(), block_outer_[b].end(), to);
      else
        std::copy(outer_j_.begin() + std::ptrdiff_t(outer_room_[b]),
                  outer_j_.begin() + std::ptrdiff_t(outer_end_[b]), to);
    });
    outer_row_.swap(fresh_row_);
    lay_out_outer(n, ob);
  }
  reselect_from(sel, row_changed_.data(), marked);
}

void SandPairs::reselect(const InnerSelection& sel) {
  if (outer_row_.size() != sel.n + 1)
    throw Error("sand pairs: a re-selection of a list built for another particle count");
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
  // the flags each particle gives the rows that list it; the blocks that hold one
  const std::size_t ob = outer_block_, nob = block_count(n, ob);
  carried_flags_.resize(n);
  partner_flags_.resize(n);
  flagged_blocks_.assign(partner_words_, 0);
  block_flagged_.resize(nob);
  for_blocks(n, ob, [&](std::size_t b, std::size_t p0, std::size_t p1) {
    std::uint8_t any = 0;
    for (std::size_t p = p0; p < p1; ++p) {
      const bool m = moved != nullptr && moved[p] != 0, r = renewed != nullptr && renewed[p] != 0;
      carried_flags_[p] = std::uint8_t((m ? kMovedPartner : 0) | (r ? kRenewedPartner : 0));
      partner_flags_[p] = r ? kRenewedPartner : 0;
      any |= carried_flags_[p];
    }
    block_flagged_[b] = any != 0;
  });
  for (std::size_t b = 0; b < nob; ++b)
    if (block_flagged_[b] != 0 && partner_words_ != 0)
      flagged_blocks_[b / 64] |= std::uint64_t(1) << (b % 64);
  // each row takes the flags of the partners it lists, without a loop per row (rows of 0 to
  // ~20 partners mispredict its exit once a row): per block, one flat pass counts each flag
  // over the pairs before each pair, and a row has a flag where its end's count passes its
  // start's. One 32-bit word holds both counts: the moved one in the low half (it may carry
  // into the high half over a block, but a row's difference, mod 2^32, is its own counts), the
  // renewed one in the high half; a row's own counts stay below 2^16 (its length, ~20). A block
  // whose rows list no partner in a block with a flag is left out.
  static_assert(kMovedPartner == 1 && kRenewedPartner == 2);
  const std::uint8_t* carried = carried_flags_.data();
  flag_counts_.resize(outer_j_.size());
  for_blocks(n, ob, [&](std::size_t b, std::size_t p0, std::size_t p1) {
    const std::uint64_t* mask = partner_blocks_.data() + b * partner_words_;
    bool reached = partner_words_ == 0;
    for (std::size_t w = 0; w < partner_words_; ++w) reached |= (mask[w] & flagged_blocks_[w]) != 0;
    if (!reached) return;
    const std::size_t k0 = outer_row_[p0], k1 = outer_end_[b];
    std::uint32_t* before = flag_counts_.data();
    std::uint32_t total = 0;
    for (std::size_t k = k0; k < k1; ++k) {
      const std::uint32_t f = carried[outer_j_[k]];
      before[k] = total;
      total += (f & 1u) | ((f & 2u) << 15);
    }
    auto count = [&](std::size_t k) { return k == k1 ? total : before[k]; };
    for (std::size_t p = p0; p < p1; ++p) {
      const std::uint32_t d = count(p + 1 < p1 ? outer_row_[p + 1] : k1) - count(outer_row_[p]);
      partner_flags_[p] |= std::uint8_t(((d & 0xFFFFu) != 0 ? kMovedPartner : 0) |
                                        ((d >> 16) != 0 ? kRenewedPartner : 0));
    }
  });
  return marked;
}

// The inner rows into each block's scratch (block_j_), row lengths into lengths[p + 1] (0 for
// the rows of a block with none to select, which is not visited): the
// outer pairs with d < ri + rj + inner_skin at the reference centres, and every outer pair of a
// particle in keep_all. A row that would be selected as it is (row_kept_[p]: an unchanged
// outer row, neither p nor a partner renewed) is not tested and not written to the scratch.
// block_used_[b]: the pairs of block b's new rows; block_dirty_[b]: one of its rows is selected.
void SandPairs::select_rows(const InnerSelection& sel, const std::uint8_t* changed, bool marked,
                            std::vector<std::uint32_t>& lengths) {
  const std::size_t n = sel.n, nb = block_count(n, sel.block);
  const ListedCentres& s = sel.at;
  const std::uint8_t* keep_all = sel.keep_all;
  // (kept rows: the same blocks of the same particles)
  marked = marked && block_ == sel.block && room_.size() == nb + 1 && row_.size() == n + 1;
  lengths.assign(n + 1, 0);
  row_kept_.resize(n);
  block_used_.resize(nb);
  block_dirty_.resize(nb);
  if (block_j_.size() < nb) block_j_.resize(nb);
  for_blocks(n, sel.block, [&](std::size_t b, std::size_t p0, std::size_t p1) {
    auto& lj = block_j_[b];
    lj.clear();
    if (marked) {  // a block with no row to select: kept as it is, its rows not visited
      std::uint8_t any = 0;
      for (std::size_t p = p0; p < p1; ++p)
        any |= std::uint8_t((partner_flags_[p] & kRenewedPartner) | (changed ? changed[p] : 0));
      if (any == 0) {
        std::fill(row_kept_.begin() + std::ptrdiff_t(p0), row_kept_.begin() + std::ptrdiff_t(p1),
                  1);
        block_used_[b] = end_[b] - room_[b], block_dirty_[b] = 0;
        return;
      }
    }
    std::size_t used = 0;
    bool dirty = false;
    for (std::size_t p = p0; p < p1; ++p) {
      row_kept_[p] = marked && (partner_flags_[p] & kRenewedPartner) == 0 &&
                     (changed == nullptr || changed[p] == 0);
      if (row_kept_[p] != 0) {
        lengths[p + 1] = (p + 1 < p1 ? row_[p + 1] : end_[b]) - row_[p];
        used += lengths[p + 1];
        continue;
      }
      dirty = true;
      const std::uint32_t *first = outer_j_.data() + outer_row_[p],
                          *last = outer_j_.data() + outer_row_end(p);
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
      used += count - start;
    }
    block_used_[b] = std::uint32_t(used);
    block_dirty_[b] = dirty;
  });
}

std::size_t SandPairs::lay_out_rooms(const std::vector<std::uint32_t>& used) {
  const std::size_t nb = used.size();
  std::size_t at = 0, live = 0;
  room_.resize(nb + 1);
  end_.resize(nb);
  for (std::size_t b = 0; b < nb; ++b) {
    const std::size_t room = room_for(used[b], 32);
    if (at + room >= kLocal) throw Error("sand pairs: more than 2^32 - 1 pairs in the list");
    room_[b] = std::uint32_t(at), end_[b] = std::uint32_t(at + used[b]);
    at += room, live += used[b];
  }
  room_[nb] = std::uint32_t(at);
  live_ = live;
  return at;
}

// Rows [pa, pb) of a block written anew from `begin` on (row_, the pairs and their springs): a
// kept row copied from the old one (old.j and its springs, [old.begin, old.end) relative to
// them), a selected row from the block's scratch at `from` (block_j_) with the springs of the
// pairs that stay (the old row is sorted by j too, so one walk along it finds them; a pair that
// leaves is open: its spring is zero). Returns the end. The old rows must not lie where the new
// ones are written, but for a row written over itself (the same place, the same length).
struct SandPairs::OldBlock {
  const std::uint32_t *begin, *end;  // row pa + r's old row: [begin[r], end[r]) of j, sx, ...
  const std::uint32_t* j;
  const double *sx, *sy, *sz, *rx, *ry, *rz;
};
std::size_t SandPairs::write_rows(std::size_t pa, std::size_t pb, const OldBlock& old,
                                  const std::uint32_t*& from, std::size_t begin, Columns to) {
  std::size_t k = begin;
  for (std::size_t p = pa; p < pb; ++p) {
    row_[p] = std::uint32_t(k);
    const std::size_t o0 = old.begin[p - pa], o1 = old.end[p - pa];
    if (row_kept_[p] != 0) {
      const std::size_t len = o1 - o0;
      std::fill(to.i + k, to.i + k + len, std::uint32_t(p));
      std::copy(old.j + o0, old.j + o1, to.j + k);
      std::copy(old.sx + o0, old.sx + o1, to.sx + k);
      std::copy(old.sy + o0, old.sy + o1, to.sy + k);
      std::copy(old.sz + o0, old.sz + o1, to.sz + k);
      if (rolling_) {
        std::copy(old.rx + o0, old.rx + o1, to.rx + k);
        std::copy(old.ry + o0, old.ry + o1, to.ry + k);
        std::copy(old.rz + o0, old.rz + o1, to.rz + k);
      }
      k += len;
      continue;
    }
    std::size_t o = o0;
    const std::size_t row_end = k + inner_row_[p + 1];
    for (; k < row_end; ++k) {
      const std::uint32_t q = *from++;
      while (o < o1 && old.j[o] < q) ++o;
      const bool kept = o < o1 && old.j[o] == q;
      const double sx = kept ? old.sx[o] : 0.0, sy = kept ? old.sy[o] : 0.0,
                   sz = kept ? old.sz[o] : 0.0;
      if (rolling_) {
        const double rx = kept ? old.rx[o] : 0.0, ry = kept ? old.ry[o] : 0.0,
                     rz = kept ? old.rz[o] : 0.0;
        to.rx[k] = rx, to.ry[k] = ry, to.rz[k] = rz;
      }
      to.i[k] = std::uint32_t(p), to.j[k] = q, to.sx[k] = sx, to.sy[k] = sy, to.sz[k] = sz;
    }
  }
  return k;
}

// A block's pairs [k0, k1) written anew: their routes local until assign_slots, its crossing
// pairs (j beyond the block) listed again.
void SandPairs::finish_block(std::size_t b, std::size_t p1, std::size_t k0, std::size_t k1) {
  std::fill(route_.begin() + std::ptrdiff_t(k0), route_.begin() + std::ptrdiff_t(k1), kLocal);
  auto& cross = block_cross_[b];
  cross.resize(k1 - k0);
  std::size_t c = 0;
  for (std::size_t a = k0; a < k1; ++a)  // (branch-free append)
    cross[c] = std::uint32_t(a), c += j[a] >= p1;
  cross.resize(c);
}

SandPairs::Columns SandPairs::columns() {
  Columns c{i.data(), j.data(), shear_x.data(), shear_y.data(), shear_z.data()};
  if (rolling_) c.rx = roll_x.data(), c.ry = roll_y.data(), c.rz = roll_z.data();
  return c;
}
SandPairs::Columns SandPairs::spare_columns() {
  Columns c{spare_i_.data(), spare_j_.data(), spare_x_.data(), spare_y_.data(), spare_z_.data()};
  if (rolling_) c.rx = spare_rx_.data(), c.ry = spare_ry_.data(), c.rz = spare_rz_.data();
  return c;
}

// Block b's new rows in its own room. A row selected as it was (the same pairs: ~99 % of the
// rows re-selected in a creeping bed) is kept like a row not selected; the kept rows move in
// runs (between two rows written anew, all shifted alike), each run once per column; the rows
// written anew are taken aside first and written last. A run shifted right is moved before the
// runs left of it, one shifted left after those left of it (the new places are in the old order:
// no run is written over one not yet moved).
void SandPairs::rewrite_in_place(std::size_t b, std::size_t p0, std::size_t p1) {
  const std::size_t rows = p1 - p0, k1 = end_[b];
  thread_local ScratchVector<std::uint32_t> new_begin, made_from, old_begin, old_end, old_j;
  thread_local ScratchVector<std::uint8_t> anew;
  thread_local ScratchVector<double> old_s[6];
  new_begin.resize(rows + 1), made_from.resize(rows), anew.resize(rows);
  auto old_end_of = [&](std::size_t p) -> std::size_t { return p + 1 < p1 ? row_[p + 1] : k1; };
  // 1. which rows are written anew (a selected row with other pairs), the new places
  const std::uint32_t* const scratch = block_j_[b].data();
  std::size_t from = 0, at = room_[b], taken = 0;
  for (std::size_t p = p0; p < p1; ++p) {
    const std::size_t r = p - p0, o0 = row_[p], o1 = old_end_of(p), len = inner_row_[p + 1];
    new_begin[r] = std::uint32_t(at);
    bool fresh = false;
    if (row_kept_[p] == 0) {
      made_from[r] = std::uint32_t(from);
      fresh = len != o1 - o0 ||
              !std::equal(scratch + from, scratch + from + len, j.begin() + std::ptrdiff_t(o0));
      from += len;
    }
    anew[r] = fresh;
    taken += fresh ? o1 - o0 : 0;
    at += len;
  }
  new_begin[rows] = std::uint32_t(at);
  // 2. the old rows of those aside
  old_begin.resize(rows), old_end.resize(rows), old_j.resize(taken);
  for (std::size_t c = 0; c < history_columns(); ++c) old_s[c].resize(taken);
  taken = 0;
  for (std::size_t p = p0; p < p1; ++p) {
    const std::size_t r = p - p0;
    if (anew[r] == 0) continue;
    const std::size_t o0 = row_[p], o1 = old_end_of(p);
    old_begin[r] = std::uint32_t(taken), old_end[r] = std::uint32_t(taken + o1 - o0);
    std::copy(j.begin() + std::ptrdiff_t(o0), j.begin() + std::ptrdiff_t(o1),
              old_j.begin() + std::ptrdiff_t(taken));
    for (std::size_t c = 0; c < history_columns(); ++c)
      std::copy(column(c)->begin() + std::ptrdiff_t(o0), column(c)->begin() + std::ptrdiff_t(o1),
                old_s[c].begin() + std::ptrdiff_t(taken));
    taken += o1 - o0;
  }
  // 3. the runs of kept rows, each moved once: right-shifted ones from the right, then
  // left-shifted ones from the left
  auto move_run = [&](std::size_t ra, std::size_t rb) {  // rows [ra, rb) of the block
    const std::size_t src = row_[p0 + ra], len = old_end_of(p0 + rb - 1) - src, dst = new_begin[ra];
    if (src == dst || len == 0) return;
    std::memmove(i.data() + dst, i.data() + src, len * sizeof(std::uint32_t));
    std::memmove(j.data() + dst, j.data() + src, len * sizeof(std::uint32_t));
    for (std::size_t c = 0; c < history_columns(); ++c)
      std::memmove(column(c)->data() + dst, column(c)->data() + src, len * sizeof(double));
  };
  auto for_runs = [&](auto&& f) {  // f(ra, rb) for each maximal run of kept rows
    for (std::size_t r = 0; r < rows;) {
      if (anew[r] != 0) {
        ++r;
        continue;
      }
      std::size_t e = r;
      while (e < rows && anew[e] == 0) ++e;
      f(r, e);
      r = e;
    }
  };
  thread_local std::vector<std::pair<std::uint32_t, std::uint32_t>> runs;
  runs.clear();
  for_runs([&](std::size_t ra, std::size_t rb) { runs.emplace_back(ra, rb); });
  for (auto it = runs.rbegin(); it != runs.rend(); ++it)
    if (new_begin[it->first] > row_[p0 + it->first]) move_run(it->first, it->second);
  for (const auto& [ra, rb] : runs)
    if (new_begin[ra] < row_[p0 + ra]) move_run(ra, rb);
  // 4. the rows written anew, from their old rows aside
  const Columns now = columns();
  const OldBlock old{old_begin.data(), old_end.data(),  old_j.data(),
                     old_s[0].data(),  old_s[1].data(), old_s[2].data(),
                     old_s[3].data(),  old_s[4].data(), old_s[5].data()};
  for (std::size_t p = p0; p < p1; ++p) {
    const std::size_t r = p - p0;
    if (anew[r] == 0) continue;
    const std::uint32_t* f = scratch + made_from[r];
    const OldBlock one{old.begin + r, old.end + r, old.j,  old.sx, old.sy,
                       old.sz,        old.rx,      old.ry, old.rz};
    write_rows(p, p + 1, one, f, new_begin[r], now);
  }
  for (std::size_t r = 0; r < rows; ++r) row_[p0 + r] = new_begin[r];
  end_[b] = new_begin[rows];
  finish_block(b, p1, room_[b], end_[b]);
}

void SandPairs::reselect_from(const InnerSelection& sel, const std::uint8_t* changed, bool marked) {
  const std::size_t n = sel.n, block = sel.block, nb = block_count(n, block);
  select_rows(sel, changed, marked, inner_row_);
  const bool same_blocks = block_ == block && room_.size() == nb + 1 && row_.size() == n + 1;
  bool fits = same_blocks;
  for (std::size_t b = 0; fits && b < nb; ++b) fits = block_used_[b] <= room_[b + 1] - room_[b];
  if (block_cross_.size() < nb) block_cross_.resize(nb);
  const Columns now = columns();
  if (fits) {
    // In place: each block with a row selected again rewritten in its room (rewrite_in_place);
    // the others stay where they are, their crossing pairs too.
    for_blocks(n, block, [&](std::size_t b, std::size_t p0, std::size_t p1) {
      if (block_dirty_[b] != 0) rewrite_in_place(b, p0, p1);
    });
    live_ = std::accumulate(block_used_.begin(), block_used_.end(), std::size_t(0));
  } else {
    // Every block laid out again, each with new slack, into the spare arrays: the old rooms
    // are read from where they are.
    const bool have_old = row_.size() == n + 1 && !end_.empty();
    const std::vector<std::uint32_t> old_end_at = end_;
    const std::size_t old_block = block_;
    old_begin_.assign(row_.begin(), row_.end());
    row_.resize(n + 1);
    const std::size_t extent = lay_out_rooms(block_used_);
    for (auto* a : {&spare_i_, &spare_j_, &route_}) prefault(*a, extent + extent / 8);
    for (std::size_t c = 0; c < history_columns(); ++c)
      prefault(*spare_column(c), extent + extent / 8);
    spare_i_.resize(extent), spare_j_.resize(extent), route_.resize(extent);
    for (std::size_t c = 0; c < history_columns(); ++c) spare_column(c)->resize(extent);
    const Columns to = spare_columns();
    for_blocks(n, block, [&](std::size_t b, std::size_t p0, std::size_t p1) {
      // the old rows' bounds, in the old rooms (of blocks of old_block particles)
      thread_local ScratchVector<std::uint32_t> old_begin, old_end;
      old_begin.resize(p1 - p0), old_end.resize(p1 - p0);
      std::size_t ob = p0 / old_block, last = std::min(n, (ob + 1) * old_block);
      for (std::size_t p = p0; p < p1; ++p) {
        if (!have_old) {
          old_begin[p - p0] = old_end[p - p0] = 0;
          continue;
        }
        while (p >= last) ++ob, last = std::min(n, (ob + 1) * old_block);
        old_begin[p - p0] = old_begin_[p];
        old_end[p - p0] = p + 1 == last ? old_end_at[ob] : old_begin_[p + 1];
      }
      const OldBlock old{old_begin.data(), old_end.data(), now.j,  now.sx, now.sy,
                         now.sz,           now.rx,         now.ry, now.rz};
      const std::uint32_t* from = block_j_[b].data();
      write_rows(p0, p1, old, from, room_[b], to);
    });
    i.swap(spare_i_), j.swap(spare_j_);
    for (std::size_t c = 0; c < history_columns(); ++c) column(c)->swap(*spare_column(c));
    for_blocks(n, block, [&](std::size_t b, std::size_t, std::size_t p1) {
      finish_block(b, p1, room_[b], end_[b]);
    });
  }
  block_ = block;
  row_.resize(n + 1);
  row_[n] = room_[nb];
  assign_slots(n, nb);
}

void SandPairs::select(const InnerSelection& sel, const std::vector<CarriedShear>& history) {
  const std::size_t n = sel.n, block = sel.block;
  select_rows(sel, nullptr, false, inner_row_);  // every row (none to keep)
  block_ = block;
  resize(lay_out_rooms(block_used_));
  row_.resize(n + 1);
  // Routes: what a pair does to j is added in the kernel when j is in i's block (the task that
  // owns i owns j; j > i, so j is in it when j < p1), else written to a slot of j's, each
  // particle's slots in pair order. The blocks here are those the kernel runs on.
  const std::size_t nb = block_used_.size();
  if (block_cross_.size() < nb) block_cross_.resize(nb);
  const Columns to = columns();
  for_blocks(n, block, [&](std::size_t b, std::size_t p0, std::size_t p1) {
    std::size_t k = room_[b];
    for (std::size_t p = p0; p < p1; ++p) row_[p] = std::uint32_t(k), k += inner_row_[p + 1];
    const std::uint32_t* from = block_j_[b].data();
    std::copy(from, from + block_used_[b], to.j + room_[b]);
    for (std::size_t p = p0; p < p1; ++p)
      std::fill(to.i + row_[p], to.i + (p + 1 < p1 ? row_[p + 1] : end_[b]), std::uint32_t(p));
    for (std::size_t c = 0; c < history_columns(); ++c)  // the carried springs are restored below
      std::fill(column(c)->begin() + room_[b], column(c)->begin() + end_[b], 0.0);
    finish_block(b, p1, room_[b], end_[b]);
  });
  row_[n] = room_[nb];
  assign_slots(n, nb);

  // Restore the carried shear springs: look each one up in its row.
  for_blocks(history.size(), 4096, [&](std::size_t, std::size_t h0, std::size_t h1) {
    for (std::size_t h = h0; h < h1; ++h) {
      const CarriedShear& c = history[h];
      const auto first = j.begin() + std::ptrdiff_t(row_begin(c.a));
      const auto last = j.begin() + std::ptrdiff_t(row_end(c.a));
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
  const BlockOf block_of(block_);
  for (std::size_t b = 0; b < nb; ++b)
    for (const std::uint32_t k : block_cross_[b]) {
      const std::uint32_t q = j[k];
      slot_owner_[route_[k] = fill_[q]++] = q;
      std::uint32_t& reach = reach_[block_of(q)];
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
  for_each_pair([&](std::size_t k) {  // g = ri + rj - d, as the kernels compute it
    const double dx = s.x[j[k]] - s.x[i[k]], dy = s.y[j[k]] - s.y[i[k]], dz = s.z[j[k]] - s.z[i[k]];
    const double d = std::max(std::sqrt(dx * dx + dy * dy + dz * dz), 1e-300);
    c += s.radius[i[k]] + s.radius[j[k]] - d > 0.0;
  });
  return c;
}

PairArrays SandPairs::arrays() {
  PairArrays a{size(),         i.data(),    j.data(),   shear_x.data(), shear_y.data(),
               shear_z.data(), sums.data(), out.data(), route_.data()};
  if (rolling_) a.roll_x = roll_x.data(), a.roll_y = roll_y.data(), a.roll_z = roll_z.data();
  return a;
}

}  // namespace dem
