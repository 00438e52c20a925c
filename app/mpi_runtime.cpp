#include "mpi_runtime.hpp"

#include <cstdio>
#include <cstdlib>
#include <string>

#include "engine/errors.hpp"

#if DEM_HAVE_MPI
#include <mpi.h>
#include <toml++/toml.h>
#include <unistd.h>

#include <chrono>
#include <deque>
#include <filesystem>
#include <map>
#include <mutex>
#include <set>
#include <sstream>
#include <thread>

#include "cases/lib/impact.hpp"
#include "engine/files.hpp"
#include "signals.hpp"
#endif

namespace dem::app {

namespace {

// Set by mpirun (Open MPI), srun (PMIx, PMI-2) and MPICH's hydra in every process they start.
bool launched_by_mpi() {
  for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_RANK", "PMI_SIZE"})
    if (const char* e = std::getenv(v); e && *e) return true;
  return false;
}

}  // namespace

#if !DEM_HAVE_MPI

MpiRuntime::MpiRuntime(int&, char**&) {
  if (launched_by_mpi())
    throw Error(
        "this dem was built without MPI, but it was started by mpirun/srun: every rank would "
        "run the whole job. Install Open MPI (apt-get install libopenmpi-dev openmpi-bin) and "
        "build again, or run dem without mpirun");
}
MpiRuntime::~MpiRuntime() = default;
int MpiRuntime::serve() {
  return 0;
}

#else

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

constexpr int kTagRequest = 1;  // a rank asks for work (with the outcome of its last unit)
constexpr int kTagCommand = 2;  // rank 0 answers: a unit, or quit
constexpr auto kPoll = std::chrono::milliseconds(2);  // no busy waiting: the cores compute

void send_text(int to, int tag, const std::string& text) {
  MPI_Send(text.data(), int(text.size()), MPI_CHAR, to, tag, MPI_COMM_WORLD);
}

// A message from `from` (or anyone) with `tag`, if one is there; `source` gets the sender.
bool try_receive(int from, int tag, std::string& text, int& source) {
  int flag = 0;
  MPI_Status st;
  MPI_Iprobe(from, tag, MPI_COMM_WORLD, &flag, &st);
  if (!flag) return false;
  int n = 0;
  MPI_Get_count(&st, MPI_CHAR, &n);
  text.assign(std::size_t(n), '\0');
  MPI_Recv(text.data(), n, MPI_CHAR, st.MPI_SOURCE, tag, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
  source = st.MPI_SOURCE;
  return true;
}

std::string receive_text(int from, int tag) {
  std::string text;
  int source = 0;
  while (!try_receive(from, tag, text, source)) std::this_thread::sleep_for(kPoll);
  return text;
}

std::string text_of(const toml::table& t) {
  std::ostringstream m;
  m << t;
  return m.str();
}

// What rank 0 sends: a unit of this batch, and a file every rank must see (the shared store).
struct Command {
  bool quit = false, quiet = false;
  std::size_t index = 0;
  std::string unit, probe, token;
  std::string to_text() const {
    if (quit) return text_of(toml::table{{"quit", true}});
    return text_of(toml::table{{"index", std::int64_t(index)},
                               {"quiet", quiet},
                               {"unit", unit},
                               {"probe", probe},
                               {"token", token}});
  }
  static Command from_text(const std::string& text) {
    const toml::table t = toml::parse(text);
    Command c;
    c.quit = t["quit"].value_or(false);
    c.quiet = t["quiet"].value_or(false);
    c.index = std::size_t(t["index"].value_or(std::int64_t(0)));
    c.unit = t["unit"].value_or(std::string());
    c.probe = t["probe"].value_or(std::string());
    c.token = t["token"].value_or(std::string());
    return c;
  }
};

std::string host_name() {
  char b[256] = {};
  gethostname(b, sizeof b - 1);
  return b;
}

constexpr const char* kNotShared =
    "dem on MPI needs the output directory on a file system every rank shares";

// Runs a unit on this rank after checking that it sees rank 0's files.
cases::UnitOutcome run_checked(const Command& c, const std::atomic<bool>* stop, bool quiet,
                               int rank) {
  std::string seen;
  try {
    seen = read_file(c.probe);
  } catch (const std::exception&) {
  }
  if (seen != c.token) {
    cases::UnitOutcome o;
    o.ok = false;
    o.message = "rank " + std::to_string(rank) + " on " + host_name() + " does not see " + c.probe +
                " that rank 0 wrote: " + kNotShared;
    return o;
  }
  try {
    return cases::run_unit(cases::WorkUnit::from_text(c.unit), stop, quiet);
  } catch (const std::exception& e) {  // a message that cannot be read: that unit fails
    cases::UnitOutcome o;
    o.ok = false, o.message = e.what();
    return o;
  }
}

// Rank 0's pool: a dispatcher thread answers the other ranks while this thread runs units too.
class MpiPool final : public cases::WorkPool {
 public:
  explicit MpiPool(int size) : size_(size), waiting_(std::size_t(size), false) {}

  void run(const std::vector<cases::CaseRequest>& requests) override {
    const auto t0 = Clock::now();
    const cases::UnitGraph g = cases::plan_units(requests);
    cases::Scheduler sched(g.after, cases::Scheduler::priorities_of(g.units));
    std::size_t todo = 0;
    for (std::size_t u = 0; u < g.units.size(); ++u)
      if (done_.count(g.units[u].key))
        sched.finish(u);
      else
        ++todo;
    if (todo == 0) return;
    // The probe: every rank must read this back before it runs anything.
    std::map<std::string, std::string> probes;  // store dir -> probe file
    const std::string token = "dem rank 0 " + host_name() + " pid " + std::to_string(getpid()) +
                              " batch " + std::to_string(++batches_);
    for (const auto& u : g.units) {
      const std::string dir = u.request.store_dir;
      if (probes.count(dir)) continue;
      fs::create_directories(dir);
      const std::string p = (fs::path(dir) / ".mpi-probe").string();
      write_file_atomically(p, token);
      probes[dir] = p;
    }
    say("mpi: " + std::to_string(todo) + " unit(s) over " + std::to_string(size_) + " ranks");
    std::mutex m;
    std::vector<int> ran_by(std::size_t(size_), 0);
    bool interrupted = false;
    auto record = [&](std::size_t u, const cases::UnitOutcome& o, int rank) {  // m held
      const cases::WorkUnit& w = g.units[u];
      ++ran_by[std::size_t(rank)];
      if (o.ok) {
        done_.insert(w.key);
        if (w.kind == cases::WorkUnit::Kind::series) ledger_[w.key] = o.counts;
        say("mpi: rank " + std::to_string(rank) + " finished " + w.label);
      } else if (o.message.find(kNotShared) != std::string::npos) {
        // A rank that cannot see the store would fail every unit it is given: stop the job.
        std::fprintf(stderr, "dem: error: %s\n", o.message.c_str());
        MPI_Abort(MPI_COMM_WORLD, 2);
      } else {
        interrupted = interrupted || o.message == "interrupted";
        say("mpi: rank " + std::to_string(rank) + ": " + w.label + " failed: " + o.message +
            " (the others go on)");
      }
      sched.finish(u);
    };
    auto command_for = [&](std::size_t u) {
      Command c;
      c.index = u, c.unit = g.units[u].to_text(), c.quiet = quiet_;
      c.probe = probes.at(g.units[u].request.store_dir), c.token = token;
      return c;
    };
    bool stop_dispatch = false;
    std::thread dispatcher([&] {
      for (;;) {
        std::string text;
        int source = 0;
        bool busy = false;
        if (try_receive(MPI_ANY_SOURCE, kTagRequest, text, source)) {
          busy = true;
          std::lock_guard<std::mutex> lock(m);
          if (!text.empty()) {
            const toml::table t = toml::parse(text);
            record(std::size_t(t["index"].value_or(std::int64_t(0))),
                   cases::UnitOutcome::from_text(t["outcome"].value_or(std::string())), source);
          }
          waiting_[std::size_t(source)] = true;
        }
        {
          std::lock_guard<std::mutex> lock(m);
          for (int r = 1; r < size_; ++r) {
            if (!waiting_[std::size_t(r)] || interrupted) continue;
            const auto u = sched.take();
            if (!u) break;
            send_text(r, kTagCommand, command_for(*u).to_text());
            waiting_[std::size_t(r)] = false;
            busy = true;
          }
          if (sched.all_finished() || stop_dispatch) return;
        }
        if (!busy) std::this_thread::sleep_for(kPoll);
      }
    });
    // This rank works too.
    for (;;) {
      std::optional<std::size_t> u;
      {
        std::lock_guard<std::mutex> lock(m);
        if (sched.all_finished()) break;
        if (stop_ && stop_->load()) interrupted = true;
        if (interrupted && sched.running() == 0) {
          stop_dispatch = true;
          break;
        }
        if (!interrupted) u = sched.take();
      }
      if (!u) {
        std::this_thread::sleep_for(kPoll * 5);
        continue;
      }
      const cases::UnitOutcome o = run_checked(command_for(*u), stop_, quiet_, 0);
      std::lock_guard<std::mutex> lock(m);
      record(*u, o, 0);
    }
    dispatcher.join();
    if (interrupted) throw cases::Interrupted();
    std::string tally;
    for (int r = 0; r < size_; ++r)
      tally += (r ? ", " : "") + std::to_string(ran_by[std::size_t(r)]);
    char line[200];
    std::snprintf(line, sizeof line, "mpi: %zu unit(s) done in %.1f s; by rank: %s", todo,
                  std::chrono::duration<double>(Clock::now() - t0).count(), tally.c_str());
    say(line);
  }

  const cases::SeriesCounts* counts(const std::string& key) const override {
    const auto it = ledger_.find(key);
    return it == ledger_.end() ? nullptr : &it->second;
  }

  // Every other rank has one request outstanding (or has had it answered with a unit whose
  // outcome comes with its next request): collect them, then tell each to quit.
  void release_ranks() {
    for (int r = 1; r < size_; ++r) {
      if (!waiting_[std::size_t(r)]) receive_text(r, kTagRequest);
      Command q;
      q.quit = true;
      send_text(r, kTagCommand, q.to_text());
    }
  }

 private:
  void say(const std::string& l) const {
    if (!quiet_) std::fprintf(stderr, "%s\n", l.c_str());
  }

  int size_;
  std::vector<bool> waiting_;  // a rank whose request is not answered yet
  std::set<std::string> done_;
  std::map<std::string, cases::SeriesCounts> ledger_;
  int batches_ = 0;
};

}  // namespace

MpiRuntime::MpiRuntime(int& argc, char**& argv) {
  if (!launched_by_mpi()) return;
  int provided = 0;
  MPI_Init_thread(&argc, &argv, MPI_THREAD_SERIALIZED, &provided);
  started_ = true;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
  MPI_Comm_size(MPI_COMM_WORLD, &size_);
  if (provided < MPI_THREAD_SERIALIZED) {
    std::fprintf(stderr,
                 "dem: error: this MPI library offers no MPI_THREAD_SERIALIZED (rank 0 answers "
                 "the other ranks from a thread of its own)\n");
    MPI_Abort(MPI_COMM_WORLD, 2);
  }
  if (rank_ == 0 && size_ > 1) pool_ = std::make_unique<MpiPool>(size_);
}

MpiRuntime::~MpiRuntime() {
  if (!started_) return;
  if (pool_) static_cast<MpiPool*>(pool_.get())->release_ranks();
  MPI_Finalize();
}

int MpiRuntime::serve() {
  StopOnSignal stop;
  send_text(0, kTagRequest, "");
  for (;;) {
    const Command c = Command::from_text(receive_text(0, kTagCommand));
    if (c.quit) return 0;
    const cases::UnitOutcome o = run_checked(c, stop.flag(), c.quiet, rank_);
    send_text(0, kTagRequest,
              text_of(toml::table{{"index", std::int64_t(c.index)}, {"outcome", o.to_text()}}));
  }
}

#endif

}  // namespace dem::app
