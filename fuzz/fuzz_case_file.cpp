// libFuzzer target: the case-file reader (TOML parsing, every key check, --set, sweeps).
// Input: the text of a case file; the bed file it may name is written next to it. Any
// dem::Error is a correct refusal; anything else (a crash, another exception) is a bug.
#include <unistd.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

#include "cases/lib/case_file.hpp"
#include "engine/errors.hpp"

namespace {
const std::filesystem::path& dir() {
  static const std::filesystem::path d =
      [] {
        const auto p = std::filesystem::temp_directory_path() /
                       ("dem_fuzz_case_" + std::to_string(::getpid()));
        std::filesystem::create_directories(p);
        std::ofstream(p / "bed.toml")
            << "[bed]\nbox = [0.5, 0.5, 0.3]\nradius = [0.012, 0.018]\ncount = 100\n";
        return p;
      }();
  return d;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  const auto path = dir() / "case.toml";
  std::ofstream(path, std::ios::binary | std::ios::trunc) << text;
  try {
    dem::cases::load_impact_case(path.string(), {"run.threads=1"});
  } catch (const dem::Error&) {
  }
  try {
    dem::cases::load_bed_case(path.string());
  } catch (const dem::Error&) {
  }
  return 0;
}
