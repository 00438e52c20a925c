#pragma once
// `dem study DIR`: runs every case of DIR/study.toml (sharing prepared beds and stored impacts),
// then writes DIR's report: report.md with the tables of spec section 8, the Labiouse
// comparison, the alpha(t) fit, the impact-position table and the sensitivity to swept
// parameters, study.json (the numbers behind the figures) and the figures.
#include <atomic>
#include <string>
#include <vector>

#include "work_units.hpp"

namespace dem::cases {

struct StudyOptions {
  std::string dir;      // holds study.toml
  std::string out_dir;  // default results/<study name>
  std::string cache_dir;
  int threads = 0;
  bool quiet = false, figures = true;
  std::vector<std::string> set;  // applied to every case
  const std::atomic<bool>* stop = nullptr;
  WorkPool* pool = nullptr;  // other processes that run the cases' series first (MPI)
};

// Returns the path of report.md. Throws Interrupted (impact.hpp) on a stop request.
std::string run_study(const StudyOptions& o, std::size_t* impacts_failed = nullptr);

}  // namespace dem::cases
