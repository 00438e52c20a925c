#pragma once
// Files that are never seen half-written: the bytes go to a temporary file in the same
// directory, which is flushed to disk and renamed over the target (atomic on POSIX).
#include <string>
#include <string_view>

namespace dem {

void write_file_atomically(const std::string& path, std::string_view bytes);
std::string read_file(const std::string& path);  // throws dem::Error naming the file
bool file_exists(const std::string& path);

// Removes from `dir` (not its subfolders) the temporary files that write_file_atomically left
// behind when its process was killed mid-write (`NAME.tmp.PID` whose PID no longer runs).
// Temporaries of live processes are kept. Returns how many were removed.
int remove_stale_temporaries(const std::string& dir);

}  // namespace dem
