#pragma once
// Per-particle byte flags.
#include <cstdint>
#include <cstring>
#include <vector>

namespace dem {

// The indices of the flagged bytes of flags[0, n), in order: eight bytes read at a time, so the
// few flagged among many (a partial rebuild's moved grains) cost a pass of n / 8 word tests.
inline void list_flagged(const std::uint8_t* flags, std::size_t n,
                         std::vector<std::uint32_t>& list) {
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

}  // namespace dem
