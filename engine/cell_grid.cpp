#include "cell_grid.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <sstream>

#include "errors.hpp"
#include "morton.hpp"
#include "parallel.hpp"

namespace dem {

void CellGrid::configure(const Box& box, double min_cell_size, double max_cells) {
  if (!(min_cell_size > 0.0)) throw Error("cell grid: cell size must be positive");
  box_ = box;
  const Vec3d e = box.extent();
  auto count = [&](double len) { return std::max(1, int(std::floor(len / min_cell_size))); };
  nx_ = count(e.x), ny_ = count(e.y), nz_ = count(e.z);
  const double cells = double(nx_) * ny_ * nz_;
  if (cells > max_cells) {
    std::ostringstream m;
    m << "cell grid: the domain box needs " << cells << " cells of " << min_cell_size << " m ("
      << nx_ << " x " << ny_ << " x " << nz_ << "), more than the " << max_cells
      << " allowed for its grains: the domain is far too large for the sand size";
    throw Error(m.str());
  }
  // Cells at least min_cell_size on every axis: the largest size that tiles the box.
  cell_ = std::max({e.x / nx_, e.y / ny_, e.z / nz_});
  if (cell_ < min_cell_size) cell_ = min_cell_size;
  inv_cell_ = 1.0 / cell_;
  const std::size_t n = std::size_t(nx_) * ny_ * nz_;
  std::vector<std::uint64_t> code(n);
  for (int iz = 0; iz < nz_; ++iz)
    for (int iy = 0; iy < ny_; ++iy)
      for (int ix = 0; ix < nx_; ++ix)
        code[linear(ix, iy, iz)] =
            morton_code(std::uint32_t(ix), std::uint32_t(iy), std::uint32_t(iz));
  std::vector<std::uint32_t> by_code(n);
  std::iota(by_code.begin(), by_code.end(), 0u);
  std::sort(by_code.begin(), by_code.end(), [&](auto a, auto b) { return code[a] < code[b]; });
  rank_.assign(n, 0);
  for (std::size_t r = 0; r < n; ++r) rank_[by_code[r]] = std::uint32_t(r);
  cell_of_rank_ = by_code;
  start_.assign(n + 1, 0);
}

std::array<int, 3> CellGrid::coords(double x, double y, double z) const {
  auto c = [&](double v, double lo, int nmax) {
    const double f = (v - lo) * inv_cell_;
    if (!(f >= 0.0)) return 0;               // also catches NaN
    if (f >= double(nmax)) return nmax - 1;  // clamp before the conversion: int(1e300) is undefined
    return int(f);
  };
  return {c(x, box_.lower.x, nx_), c(y, box_.lower.y, ny_), c(z, box_.lower.z, nz_)};
}

void CellGrid::bin(const double* x, const double* y, const double* z, std::size_t n) {
  key_.resize(n);
  for_blocks(n, 4096, [&](std::size_t, std::size_t b, std::size_t e) {
    for (std::size_t i = b; i < e; ++i) key_[i] = rank_of(x[i], y[i], z[i]);
  });
  std::fill(start_.begin(), start_.end(), 0u);
  for (std::size_t i = 0; i < n; ++i) ++start_[key_[i] + 1];
  std::partial_sum(start_.begin(), start_.end(), start_.begin());
  order_.resize(n);
  sorted_ = false;
  fill_.assign(start_.begin(), start_.end() - 1);
  for (std::size_t i = 0; i < n; ++i) order_[fill_[key_[i]]++] = std::uint32_t(i);
}

void CellGrid::mark_sorted() {
  std::iota(order_.begin(), order_.end(), 0u);
  sorted_ = true;
}

}  // namespace dem
