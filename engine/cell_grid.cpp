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

void CellGrid::rebin(const double* x, const double* y, const double* z, std::size_t n,
                     const std::uint32_t* moved, std::size_t count) {
  const std::size_t cells = rank_.size();
  if (key_.size() != n || order_.size() != n) return bin(x, y, z, n);  // (nothing binned)
  arrivals_.clear(), touched_.clear();
  for (std::size_t m = 0; m < count; ++m) {
    const std::uint32_t p = moved[m], k = rank_of(x[p], y[p], z[p]);
    if (k == key_[p]) continue;
    arrivals_.emplace_back(k, p);
    touched_.push_back(k), touched_.push_back(key_[p]);
  }
  if (arrivals_.empty()) return;
  delta_.resize(cells, 0), leaving_.resize(n, 0);
  for (const auto& [k, p] : arrivals_) ++delta_[k], --delta_[key_[p]], leaving_[p] = 1;
  std::sort(arrivals_.begin(), arrivals_.end());  // by cell, then by index
  std::sort(touched_.begin(), touched_.end());
  touched_.erase(std::unique(touched_.begin(), touched_.end()), touched_.end());
  // the new cell starts: the old counts, shifted by each touched cell's difference
  new_start_.resize(cells + 1);
  new_start_[0] = 0;
  std::int64_t shift = 0;
  std::size_t from = 0;  // the cell where the run of untouched cells begins
  for (const std::uint32_t t : touched_) {
    for (std::size_t r = from; r <= t; ++r) new_start_[r] = std::uint32_t(start_[r] + shift);
    shift += delta_[t];
    from = t + 1;
  }
  for (std::size_t r = from; r <= cells; ++r) new_start_[r] = std::uint32_t(start_[r] + shift);
  // the new order: each run of untouched cells copied as it is, each touched cell's stayers
  // merged with its arrivals (both in index order)
  new_order_.resize(n);
  from = 0;
  std::size_t a = 0;
  for (const std::uint32_t t : touched_) {
    std::copy(order_.begin() + start_[from], order_.begin() + start_[t],
              new_order_.begin() + new_start_[from]);
    std::size_t out = new_start_[t];
    for (std::uint32_t g = start_[t]; g < start_[t + 1]; ++g) {
      const std::uint32_t q = order_[g];
      if (leaving_[q] != 0) continue;
      for (; a < arrivals_.size() && arrivals_[a].first == t && arrivals_[a].second < q; ++a)
        new_order_[out++] = arrivals_[a].second;
      new_order_[out++] = q;
    }
    for (; a < arrivals_.size() && arrivals_[a].first == t; ++a)
      new_order_[out++] = arrivals_[a].second;
    from = t + 1;
  }
  std::copy(order_.begin() + start_[from], order_.end(), new_order_.begin() + new_start_[from]);
  for (const auto& [k, p] : arrivals_)
    leaving_[p] = 0, delta_[key_[p]] = 0, delta_[k] = 0, key_[p] = k;
  order_.swap(new_order_);
  start_.swap(new_start_);
  sorted_ = false;
}

void CellGrid::mark_sorted() {
  std::iota(order_.begin(), order_.end(), 0u);
  // the particles are now in cell order: each one's cell is where its index falls
  key_.resize(order_.size());
  for (std::size_t r = 0; r + 1 < start_.size(); ++r)
    std::fill(key_.begin() + start_[r], key_.begin() + start_[r + 1], std::uint32_t(r));
  sorted_ = true;
}

}  // namespace dem
