// libFuzzer target: the checkpoint reader, with and without the checksum check (so mutations
// reach the structure checks behind it), and the restore of a decoded state. A dem::Error is a
// correct refusal; a crash, a hang or another exception is a bug.
#include <cstdint>
#include <cstring>
#include <string>

#include "engine/checkpoint.hpp"
#include "engine/errors.hpp"
#include "engine/simulation.hpp"

namespace {
void try_restore(const dem::SimulationState& st) {
  if (st.store.size() > 20000) return;  // keep one input fast
  const dem::Vec3d e = st.config.domain.extent();
  if (!(e.x * e.y * e.z < 1e6)) return;
  dem::Simulation sim(st, 1);
  (void)sim.particle_count();
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  try {
    try_restore(dem::decode_checkpoint(bytes, "fuzz").state);
  } catch (const dem::Error&) {
  }
  if (size >= 32) {  // the same bytes with a correct checksum
    std::string fixed = bytes;
    const std::uint64_t sum = dem::fnv1a64(std::string_view(fixed).substr(32));
    std::memcpy(fixed.data() + 24, &sum, 8);
    try {
      try_restore(dem::decode_checkpoint(fixed, "fuzz").state);
    } catch (const dem::Error&) {
    }
  }
  return 0;
}
