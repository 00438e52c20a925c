#pragma once
// Uniform cell grid over the domain, cells numbered along the Morton curve. Sized from the sand
// only (cell >= largest sand diameter + skin); large bodies never enter it. Coordinates are
// clamped to the grid: clamping is monotone and 1-Lipschitz per axis, so two particles closer
// than a cell always land in the same or adjacent cells, even outside the box.
#include <algorithm>
#include <array>
#include <cstdint>
#include <utility>
#include <vector>

#include "box.hpp"

namespace dem {

class CellGrid {
 public:
  // Cells of at least min_cell_size tiling the box; refuses (dem::Error) a grid of more than
  // max_cells cells (a domain far too large for the sand: the grid's tables and its Morton
  // ranking grow with the cells, not with the grains).
  void configure(const Box& box, double min_cell_size, double max_cells);
  void clear() { *this = CellGrid{}; }  // unconfigured: cells() == 0

  std::array<int, 3> coords(double x, double y, double z) const;
  std::uint32_t rank(int ix, int iy, int iz) const { return rank_[linear(ix, iy, iz)]; }
  std::uint32_t rank_of(double x, double y, double z) const {
    const auto c = coords(x, y, z);
    return rank(c[0], c[1], c[2]);
  }

  // Bins n particles: afterwards members(r) lists the particles of the cell of Morton rank r,
  // in increasing index order (a stable counting sort).
  void bin(const double* x, const double* y, const double* z, std::size_t n);
  // The same as bin() where only the particles listed in moved[0, count) (ascending) may have
  // changed cells since the last bin() or rebin() of these n particles: only those are placed
  // again, the cells between them shifted as runs (the grid is as bin() would make it).
  void rebin(const double* x, const double* y, const double* z, std::size_t n,
             const std::uint32_t* moved, std::size_t count);
  const std::vector<std::uint32_t>& order() const { return order_; }  // particles by cell
  std::uint32_t begin(std::uint32_t r) const { return start_[r]; }
  std::uint32_t end(std::uint32_t r) const { return start_[r + 1]; }
  // After the store has been permuted by order(): members are contiguous index ranges.
  void mark_sorted();
  bool is_sorted() const { return sorted_; }  // order() is the identity

  std::array<int, 3> dims() const { return {nx_, ny_, nz_}; }
  // Calls f(rank) for the cell c and each of its (up to 26) neighbours inside the grid.
  template <class F>
  void for_each_neighbour_cell(const std::array<int, 3>& c, F&& f) const {
    for (int z = std::max(c[2] - 1, 0); z <= std::min(c[2] + 1, nz_ - 1); ++z)
      for (int y = std::max(c[1] - 1, 0); y <= std::min(c[1] + 1, ny_ - 1); ++y)
        for (int x = std::max(c[0] - 1, 0); x <= std::min(c[0] + 1, nx_ - 1); ++x) f(rank(x, y, z));
  }
  std::array<int, 3> coords_of_rank(std::uint32_t r) const {
    const std::uint32_t l = cell_of_rank_[r];
    return {int(l % std::uint32_t(nx_)), int(l / std::uint32_t(nx_) % std::uint32_t(ny_)),
            int(l / std::uint32_t(nx_ * ny_))};
  }
  double cell_size() const { return cell_; }
  std::size_t cells() const { return rank_.size(); }

 private:
  std::size_t linear(int ix, int iy, int iz) const {
    return (std::size_t(iz) * std::size_t(ny_) + std::size_t(iy)) * std::size_t(nx_) +
           std::size_t(ix);
  }
  Box box_{};
  double cell_ = 1.0, inv_cell_ = 1.0;
  int nx_ = 1, ny_ = 1, nz_ = 1;
  std::vector<std::uint32_t> rank_;          // linear cell -> Morton rank
  std::vector<std::uint32_t> cell_of_rank_;  // Morton rank -> linear cell
  std::vector<std::uint32_t> start_;         // by rank, size cells + 1
  std::vector<std::uint32_t> order_;
  std::vector<std::uint32_t> key_, fill_;  // key_[p]: p's cell rank, as binned
  // rebin scratch: the particles that change cells (new rank, particle), sorted; the cells they
  // leave or enter; the new tables before they replace the old
  std::vector<std::pair<std::uint32_t, std::uint32_t>> arrivals_;
  std::vector<std::uint32_t> touched_, new_start_, new_order_;
  std::vector<std::int32_t> delta_;    // per cell: arrivals - departures (zero between rebins)
  std::vector<std::uint8_t> leaving_;  // per particle: changes cells (zero between rebins)
  bool sorted_ = false;
};

}  // namespace dem
