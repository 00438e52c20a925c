#pragma once
// The broad phase's distance test: which of a cell neighbourhood's candidates are within reach
// of a grain, eight at a time (AVX-512) and the rest one by one.
#include <cstddef>
#include <cstdint>
#include <xsimd/xsimd.hpp>  // XSIMD_WITH_AVX512F and the intrinsics

#include "vec3.hpp"

namespace dem {

struct Candidates {  // a neighbourhood's grains: index, centre, radius plus the skin
  const std::uint32_t* index;
  const double *x, *y, *z, *reach;
  std::size_t count;
};

// Writes to out the candidates q > p with |c_q - c_p| < r_p + reach_q, in candidate order, and
// returns how many. out must have room for c.count entries (every lane of a batch is stored,
// the hits compressed to the front).
inline std::size_t append_within_reach(const Candidates& c, std::uint32_t p, const Vec3d& at,
                                       double radius, std::uint32_t* out) {
  std::size_t count = 0, k = 0;
#if XSIMD_WITH_AVX512F
  const __m512d px = _mm512_set1_pd(at.x), py = _mm512_set1_pd(at.y), pz = _mm512_set1_pd(at.z);
  const __m512d pr = _mm512_set1_pd(radius);
  const __m256i pidx = _mm256_set1_epi32(int(p));
  for (; k + 8 <= c.count; k += 8) {
    const __m512d dx = _mm512_sub_pd(_mm512_loadu_pd(c.x + k), px);
    const __m512d dy = _mm512_sub_pd(_mm512_loadu_pd(c.y + k), py);
    const __m512d dz = _mm512_sub_pd(_mm512_loadu_pd(c.z + k), pz);
    const __m512d reach = _mm512_add_pd(pr, _mm512_loadu_pd(c.reach + k));
    const __m512d d2 = _mm512_add_pd(_mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy)),
                                     _mm512_mul_pd(dz, dz));
    const __m256i q = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(c.index + k));
    const __mmask8 hit = _mm512_cmp_pd_mask(d2, _mm512_mul_pd(reach, reach), _CMP_LT_OQ) &
                         _mm256_cmpgt_epu32_mask(q, pidx);
    // compress in a register, then store all 8 lanes (room: k + 8 <= c.count); the
    // compress-to-memory form is slower (measured: docs/performance/HISTORY.md)
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + count),
                        _mm256_maskz_compress_epi32(hit, q));
    count += std::size_t(__builtin_popcount(hit));
  }
#endif
  for (; k < c.count; ++k) {  // branch-free append
    const double ddx = c.x[k] - at.x, ddy = c.y[k] - at.y, ddz = c.z[k] - at.z,
                 reach = radius + c.reach[k];
    out[count] = c.index[k];
    count += (c.index[k] > p) & (ddx * ddx + ddy * ddy + ddz * ddz < reach * reach);
  }
  return count;
}

}  // namespace dem
