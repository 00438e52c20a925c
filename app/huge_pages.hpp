#pragma once
// Transparent huge pages for the heap. glibc's malloc marks its heap for them (madvise, which
// Debian's default `/sys/kernel/mm/transparent_hugepage/enabled` = madvise honours) when the
// tunable glibc.malloc.hugetlb=1 is set, and it reads its tunables only as a process starts; so
// `dem` starts itself once more with it added (main.cpp). The pair kernel's and the gather's
// scattered reads then miss the TLB less: ~4 % of the step at 77k grains, ~5 % at 1.2M
// (docs/PERFORMANCE.md, "Huge pages"); the results are the same bit for bit.
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <optional>
#include <string>
#include <string_view>

namespace dem::app {

inline constexpr std::string_view kHugePageTunable = "glibc.malloc.hugetlb=1";

// GLIBC_TUNABLES as `dem` wants it, given its value now and DEM_HUGE_PAGES's (either may be
// null: unset); nullopt where nothing is to change: already asked for (or another hugetlb
// setting chosen), or DEM_HUGE_PAGES=0 (under valgrind, say: it would not follow the restart).
inline std::optional<std::string> tunables_with_huge_pages(const char* tunables,
                                                           const char* dem_huge_pages) {
  if (dem_huge_pages != nullptr && std::string_view(dem_huge_pages) == "0") return std::nullopt;
  const std::string now = tunables == nullptr ? "" : tunables;
  if (now.find("glibc.malloc.hugetlb") != std::string::npos) return std::nullopt;
  return now.empty() ? std::string(kHugePageTunable) : now + ":" + std::string(kHugePageTunable);
}

// Whether this process started with glibc's huge pages asked for (`dem bench` reports it).
inline bool huge_pages_asked(const char* tunables) {
  return tunables != nullptr &&
         std::string_view(tunables).find(kHugePageTunable) != std::string_view::npos;
}

// A field's value in kB from the text of /proc/PID/smaps_rollup ("AnonHugePages:   1583104 kB");
// nullopt where the field is absent (an older kernel) or its value unreadable.
inline std::optional<long long> smaps_field_kb(std::string_view rollup, std::string_view field) {
  if (field.empty()) return std::nullopt;
  std::size_t at = 0;
  while ((at = rollup.find(field, at)) != std::string_view::npos) {
    const bool line_start = at == 0 || rollup[at - 1] == '\n';
    const std::size_t colon = at + field.size();
    if (line_start && colon < rollup.size() && rollup[colon] == ':') {
      const std::string rest(rollup.substr(colon + 1, 32));
      char* end = nullptr;
      const long long kb = std::strtoll(rest.c_str(), &end, 10);
      if (end != rest.c_str() && kb >= 0) return kb;
      return std::nullopt;
    }
    at = colon;
  }
  return std::nullopt;
}

// The process's anonymous memory in transparent huge pages now, in MB (AnonHugePages: the heap's
// huge pages and any other anonymous mapping's; asking is not being granted: the kernel may have
// none free, or THP may be off; under THP `enabled=always` there are some without the tunable);
// nullopt where /proc/self/smaps_rollup cannot be read or has no such field.
inline std::optional<double> huge_pages_resident_mb() {
  std::ifstream in("/proc/self/smaps_rollup");
  if (!in) return std::nullopt;
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const auto kb = smaps_field_kb(text, "AnonHugePages");
  if (!kb) return std::nullopt;
  return static_cast<double>(*kb) / 1024.0;
}

}  // namespace dem::app
