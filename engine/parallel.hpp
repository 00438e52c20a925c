#pragma once
// Fixed-size blocks over [0, n): the split never depends on the thread count, so per-block
// results combined in block order are the same for any number of threads.
#include <oneapi/tbb/blocked_range.h>
#include <oneapi/tbb/parallel_for.h>
#include <oneapi/tbb/partitioner.h>

#include <algorithm>
#include <cstddef>

namespace dem {

inline std::size_t block_count(std::size_t n, std::size_t block) {
  return (n + block - 1) / block;
}

template <class F>
void for_blocks(std::size_t n, std::size_t block, F&& f) {
  const std::size_t nb = block_count(n, block);
  tbb::parallel_for(
      tbb::blocked_range<std::size_t>(0, nb, 1),
      [&](const tbb::blocked_range<std::size_t>& r) {
        for (std::size_t b = r.begin(); b != r.end(); ++b)
          f(b, b * block, std::min(n, (b + 1) * block));
      },
      tbb::simple_partitioner());
}

}  // namespace dem
