#pragma once
// The deepest contact of a set of contacts: its overlap g over the grain's radius, the measure
// of the instability guard (SimulationConfig::max_overlap_fraction).
#include <cstdint>

namespace dem {

struct DeepestOverlap {
  double ratio = 0.0;            // g / r of the grain
  std::uint32_t particle = ~0u;  // the grain's index; ~0u: no contact
  std::uint32_t partner = 0;     // the wall's index, or the large body's id
  // Keeps the larger ratio; on a tie the first seen (callers go in a fixed order).
  void take(double r, std::uint32_t p, std::uint32_t q) {
    if (r > ratio) *this = {r, p, q};
  }
  void take(const DeepestOverlap& o) {
    if (o.particle != ~0u) take(o.ratio, o.particle, o.partner);
  }
};

}  // namespace dem
