#pragma once
// Checkpoint files: a simulation state plus the case layer's metadata (free text, JSON by
// convention). Layout: an 8-byte magic, the format version, the payload length and an FNV-1a
// 64-bit checksum of the payload, then the payload. A file that is truncated, corrupt, of
// another format version or inconsistent is refused with a message naming the file and the
// problem; it is never read as garbage.
#include <cstdint>
#include <string>
#include <string_view>

#include "state.hpp"

namespace dem {

// Written: version 6. Read: 1 (first), 2 (walls may be moving discs), 3 (the guard's
// stop_outside_domain setting), 4 (a body's sand, wall and body forces apart), 5 (sand-body
// springs keyed by the body's id; before: by its index, converted on reading), 6 (the law's
// policy, after the contact table; before: the spec's).
inline constexpr std::uint32_t kCheckpointVersion = 7;
inline constexpr std::uint32_t kOldestCheckpointVersion = 1;

struct Checkpoint {
  SimulationState state;
  std::string metadata;
};

std::string encode_checkpoint(const SimulationState& state, std::string_view metadata);
// `source` names the bytes in messages (the file name). verify_checksum = false is for the
// fuzzer, so that it reaches the structure checks behind the checksum.
Checkpoint decode_checkpoint(std::string_view bytes, const std::string& source,
                             bool verify_checksum = true);

void write_checkpoint(const std::string& path, const SimulationState& state,
                      std::string_view metadata);  // atomic: temporary file + rename
Checkpoint read_checkpoint(const std::string& path);
// A file meant as a checkpoint: named *.ckpt or starting with the checkpoint's magic bytes
// (read_checkpoint then says what is wrong with it, if anything).
bool looks_like_checkpoint(const std::string& path);

std::uint64_t fnv1a64(std::string_view bytes);

}  // namespace dem
