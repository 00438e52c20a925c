#pragma once
// Small text forms the case layer shares: a 64-bit key as 16 hex digits (store directory names),
// and a duration for progress lines.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <string>

namespace dem::cases {

inline std::string hex(std::uint64_t h) {
  char b[17];
  std::snprintf(b, sizeof b, "%016llx", static_cast<unsigned long long>(h));
  return b;
}

// "1h05m" above an hour, else "4m07s"; "?" when unknown.
inline std::string eta_text(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "?";
  char b[64];
  const long s = long(seconds);
  if (s >= 3600)
    std::snprintf(b, sizeof b, "%ldh%02ldm", s / 3600, (s / 60) % 60);
  else
    std::snprintf(b, sizeof b, "%ldm%02lds", s / 60, s % 60);
  return b;
}

}  // namespace dem::cases
