#pragma once
// Files that are never seen half-written: the bytes go to a temporary file in the same
// directory, which is flushed to disk and renamed over the target (atomic on POSIX).
#include <string>
#include <string_view>

namespace dem {

void write_file_atomically(const std::string& path, std::string_view bytes);
std::string read_file(const std::string& path);  // throws dem::Error naming the file
bool file_exists(const std::string& path);

}  // namespace dem
