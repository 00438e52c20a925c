#pragma once
// In-register transposes (AVX-512) between eight particles' 4-double chunks and four 8-lane
// batches: the packed kernel's loads and records, the packed rows written by the drift, and the
// gather's records. Chunks are 32-byte aligned.
#include <cstdint>
#include <xsimd/xsimd.hpp>

#include "simd_ops.hpp"

namespace dem::simd {

#if XSIMD_WITH_AVX512F
static_assert(Batch::size == 8);
// GCC 12's intrinsics pass a self-initialised _mm512_undefined_pd() as the unused merge source;
// inlined here, -W(maybe-)uninitialized flags it (a false positive: every lane is written).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wuninitialized"
#if !defined(__clang__)  // (a GCC warning; clang does not know it)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

// chunk(l) is lane l's 4 doubles; out[c] holds element c of every lane.
template <class Chunk>
inline void load_transposed(Chunk&& chunk, Batch out[4]) {
  auto ld = [&](int l) { return _mm256_load_pd(chunk(l)); };
  const __m512d t0 =
      _mm512_insertf64x4(_mm512_zextpd256_pd512(ld(0)), ld(4), 1);  // a0 b0 c0 d0 | a4 ..
  const __m512d t1 = _mm512_insertf64x4(_mm512_zextpd256_pd512(ld(1)), ld(5), 1);
  const __m512d t2 = _mm512_insertf64x4(_mm512_zextpd256_pd512(ld(2)), ld(6), 1);
  const __m512d t3 = _mm512_insertf64x4(_mm512_zextpd256_pd512(ld(3)), ld(7), 1);
  const __m512d u0 = _mm512_unpacklo_pd(t0, t1);  // a0 a1 c0 c1 | a4 a5 c4 c5
  const __m512d u1 = _mm512_unpackhi_pd(t0, t1);  // b0 b1 d0 d1 | b4 b5 d4 d5
  const __m512d u2 = _mm512_unpacklo_pd(t2, t3);  // a2 a3 c2 c3 | a6 a7 c6 c7
  const __m512d u3 = _mm512_unpackhi_pd(t2, t3);
  const __m512i lo = _mm512_setr_epi64(0, 1, 8, 9, 4, 5, 12, 13),
                hi = _mm512_setr_epi64(2, 3, 10, 11, 6, 7, 14, 15);
  out[0] = Batch(_mm512_permutex2var_pd(u0, lo, u2));
  out[1] = Batch(_mm512_permutex2var_pd(u1, lo, u3));
  out[2] = Batch(_mm512_permutex2var_pd(u0, hi, u2));
  out[3] = Batch(_mm512_permutex2var_pd(u1, hi, u3));
}

// The inverse of load_transposed, in registers: four batches a b c d as eight chunks [a b c d]
// of lanes 0..7, two to a register: lanes 0 | 2 in the halves of c02, 1 | 3 in c13, 4 | 6 in
// c46, 5 | 7 in c57.
struct Chunks {
  __m512d c02, c13, c46, c57;
};
inline Chunks to_chunks(const Batch& a, const Batch& b, const Batch& c, const Batch& d) {
  const __m512d u0 = _mm512_unpacklo_pd(a, b), u1 = _mm512_unpackhi_pd(a, b);  // a0 b0 | a2 b2 ..
  const __m512d u2 = _mm512_unpacklo_pd(c, d), u3 = _mm512_unpackhi_pd(c, d);
  const __m512i even = _mm512_setr_epi64(0, 1, 8, 9, 2, 3, 10, 11),
                odd = _mm512_setr_epi64(4, 5, 12, 13, 6, 7, 14, 15);
  return Chunks{_mm512_permutex2var_pd(u0, even, u2), _mm512_permutex2var_pd(u1, even, u3),
                _mm512_permutex2var_pd(u0, odd, u2), _mm512_permutex2var_pd(u1, odd, u3)};
}

// Lane l's [a b c d] stored at chunk(l).
template <class Chunk>
inline void store_transposed(const Batch& a, const Batch& b, const Batch& c, const Batch& d,
                             Chunk&& chunk) {
  const Chunks k = to_chunks(a, b, c, d);
  _mm256_store_pd(chunk(0), _mm512_castpd512_pd256(k.c02));
  _mm256_store_pd(chunk(2), _mm512_extractf64x4_pd(k.c02, 1));
  _mm256_store_pd(chunk(1), _mm512_castpd512_pd256(k.c13));
  _mm256_store_pd(chunk(3), _mm512_extractf64x4_pd(k.c13, 1));
  _mm256_store_pd(chunk(4), _mm512_castpd512_pd256(k.c46));
  _mm256_store_pd(chunk(6), _mm512_extractf64x4_pd(k.c46, 1));
  _mm256_store_pd(chunk(5), _mm512_castpd512_pd256(k.c57));
  _mm256_store_pd(chunk(7), _mm512_extractf64x4_pd(k.c57, 1));
}
// views.hpp's add_record with the record in a register: sum += rec, but the largest g/2 (lane 3).
inline void add_record(double* sum, __m512d rec) {
  const __m512d old = _mm512_load_pd(sum);
  _mm512_store_pd(sum, _mm512_mask_max_pd(_mm512_add_pd(old, rec), 0x08, old, rec));
}
// The lanes whose byte flag (flags[l], l < 8) is set, as a mask (the bytes widened in a register:
// a loop over them branched).
inline __mmask8 flagged_lanes(const std::uint8_t* flags) {
  const __m512i wide =
      _mm512_cvtepu8_epi64(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(flags)));
  return _mm512_test_epi64_mask(wide, wide);
}
#pragma GCC diagnostic pop
#endif

// Eight-double records of kWidth particles (rows, 64-byte aligned) into 8 batches: out[c] holds
// element c of every row.
inline void load_records_transposed(const double* rows, Batch out[8]) {
#if XSIMD_WITH_AVX512F
  load_transposed([&](int l) { return rows + 8 * l; }, out);
  load_transposed([&](int l) { return rows + 8 * l + 4; }, out + 4);
#else
  for (std::size_t c = 0; c < 8; ++c) {
    alignas(64) double column[kWidth];
    for (std::size_t l = 0; l < kWidth; ++l) column[l] = rows[8 * l + c];
    out[c] = Batch::load_aligned(column);
  }
#endif
}

}  // namespace dem::simd
