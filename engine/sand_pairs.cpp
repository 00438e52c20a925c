#include "sand_pairs.hpp"

#include <algorithm>
#include <numeric>

#include "parallel.hpp"

namespace dem {

std::vector<CarriedShear> SandPairs::carry_history(
    const std::vector<std::uint32_t>& new_of_old) const {
  std::vector<CarriedShear> out;
  for (std::size_t k = 0; k < size(); ++k) {
    if (shear_x[k] == 0.0 && shear_y[k] == 0.0 && shear_z[k] == 0.0) continue;
    const std::uint32_t a = new_of_old[i[k]], b = new_of_old[j[k]];
    if (a < b)
      out.push_back({a, b, shear_x[k], shear_y[k], shear_z[k]});
    else  // the pair turned round: the spring on the new first particle is the opposite one
      out.push_back({b, a, -shear_x[k], -shear_y[k], -shear_z[k]});
  }
  return out;
}

void SandPairs::resize(std::size_t n) {
  for (auto* a : {&i, &j}) a->resize(n);
  for (auto* a : {&shear_x, &shear_y, &shear_z, &force_x, &force_y, &force_z, &moment_x, &moment_y,
                  &moment_z, &half_overlap})
    a->assign(n, 0.0);
}

void SandPairs::build(const CellGrid& grid, const ParticleStore& s, double skin,
                      const std::vector<CarriedShear>& history, std::size_t block) {
  const std::size_t n = s.size();
  const auto dims = grid.dims();
  const auto& order = grid.order();
  const std::size_t nb = block_count(n, block);
  std::vector<std::vector<std::uint32_t>> bi(nb), bj(nb);
  for_blocks(n, block, [&](std::size_t b, std::size_t p0, std::size_t p1) {
    auto& li = bi[b];
    auto& lj = bj[b];
    for (std::size_t p = p0; p < p1; ++p) {
      const double xi = s.x[p], yi = s.y[p], zi = s.z[p], ri = s.radius[p] + skin;
      const auto c = grid.coords(xi, yi, zi);
      for (int dz = -1; dz <= 1; ++dz) {
        const int cz = c[2] + dz;
        if (cz < 0 || cz >= dims[2]) continue;
        for (int dy = -1; dy <= 1; ++dy) {
          const int cy = c[1] + dy;
          if (cy < 0 || cy >= dims[1]) continue;
          for (int dx = -1; dx <= 1; ++dx) {
            const int cx = c[0] + dx;
            if (cx < 0 || cx >= dims[0]) continue;
            const std::uint32_t r = grid.rank(cx, cy, cz);
            for (std::uint32_t m = grid.begin(r); m < grid.end(r); ++m) {
              const std::uint32_t q = order[m];
              if (q <= p) continue;
              const double ddx = s.x[q] - xi, ddy = s.y[q] - yi, ddz = s.z[q] - zi;
              const double reach = ri + s.radius[q];
              if (ddx * ddx + ddy * ddy + ddz * ddz < reach * reach) {
                li.push_back(std::uint32_t(p));
                lj.push_back(q);
              }
            }
          }
        }
      }
    }
    // rows sorted by j: a fixed order, independent of the cell visiting order
    std::vector<std::size_t> idx(li.size());
    std::iota(idx.begin(), idx.end(), 0);
    std::stable_sort(idx.begin(), idx.end(), [&](auto a, auto b2) {
      return li[a] != li[b2] ? li[a] < li[b2] : lj[a] < lj[b2];
    });
    std::vector<std::uint32_t> si(li.size()), sj(lj.size());
    for (std::size_t k = 0; k < idx.size(); ++k) si[k] = li[idx[k]], sj[k] = lj[idx[k]];
    li.swap(si), lj.swap(sj);
  });
  std::vector<std::size_t> offset(nb + 1, 0);
  for (std::size_t b = 0; b < nb; ++b) offset[b + 1] = offset[b] + bi[b].size();
  resize(offset[nb]);
  for_blocks(nb, 1, [&](std::size_t b, std::size_t, std::size_t) {
    std::copy(bi[b].begin(), bi[b].end(), i.begin() + std::ptrdiff_t(offset[b]));
    std::copy(bj[b].begin(), bj[b].end(), j.begin() + std::ptrdiff_t(offset[b]));
  });

  // Rows (pairs where p is i) and columns (pairs where p is j), both in pair order.
  const std::size_t np = size();
  row_.assign(n + 1, 0);
  col_.assign(n + 1, 0);
  for (std::size_t k = 0; k < np; ++k) ++row_[i[k] + 1], ++col_[j[k] + 1];
  std::partial_sum(row_.begin(), row_.end(), row_.begin());
  std::partial_sum(col_.begin(), col_.end(), col_.begin());
  col_pair_.resize(np);
  {
    std::vector<std::uint32_t> fill(col_.begin(), col_.end() - 1);
    for (std::size_t k = 0; k < np; ++k) col_pair_[fill[j[k]]++] = std::uint32_t(k);
  }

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
    }
  });
}

PairArrays SandPairs::arrays() {
  return {size(),          i.data(),        j.data(),           shear_x.data(), shear_y.data(),
          shear_z.data(),  force_x.data(),  force_y.data(),     force_z.data(), moment_x.data(),
          moment_y.data(), moment_z.data(), half_overlap.data()};
}

}  // namespace dem
