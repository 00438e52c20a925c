#pragma once
// Helpers of the tests that run the `dem` program (the target defines DEM_BINARY and
// DEM_TEST_CACHE): a scratch directory, the shared bed cache, and running a command.
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <string>

#include "engine/checkpoint.hpp"
#include "engine/files.hpp"

namespace dem::test {

// An empty directory `name` under a per-process folder `prefix_<pid>` in the temporary directory.
inline std::filesystem::path scratch_dir(const std::string& prefix, const std::string& name) {
  const std::filesystem::path p =
      std::filesystem::temp_directory_path() / (prefix + "_" + std::to_string(::getpid())) / name;
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p;
}

// Prepared beds shared by the test processes of this build (the tiny bed is prepared once;
// concurrent writers rename the same bytes into place).
inline std::filesystem::path bed_cache() {
  const std::filesystem::path p =
      std::filesystem::path(DEM_TEST_CACHE) / ("format-" + std::to_string(kCheckpointVersion));
  std::filesystem::create_directories(p);
  return p;
}

// Runs `dem ARGS`, its output (stdout and stderr) into *output; returns the exit code.
inline int run_dem(const std::string& args, std::string* output = nullptr) {
  const std::string log =
      (std::filesystem::temp_directory_path() / ("dem_cmd_" + std::to_string(::getpid()) + ".log"))
          .string();
  const int rc =
      std::system((std::string(DEM_BINARY) + " " + args + " > " + log + " 2>&1").c_str());
  if (output) *output = read_file(log);
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

}  // namespace dem::test
