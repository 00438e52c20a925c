// Checkpoints: an exact round trip (save, load, continue == never stopped, shear history
// included, with a rock in the bed) and refusal of truncated, corrupt and foreign files.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

#include "engine/checkpoint.hpp"
#include "engine/errors.hpp"
#include "engine/files.hpp"
#include "engine/simulation.hpp"
#include "support.hpp"

namespace dem {
namespace {

SimulationConfig config(int threads) {
  return test::pile_config(threads);  // (the guard at 4 r: the soft rock, E* 3e5 Pa)
}

// A piling bed with a rock falling into it: contacts with shear history of every kind.
std::unique_ptr<Simulation> piling_bed(int threads) {
  auto sim = std::make_unique<Simulation>(config(threads));
  sim->set_contact(0, 0, PairParams::given(2e4, 2e3, 0.5, 0.2, 0.2));
  sim->set_contact(0, 1, PairParams::deformability(3e5, 10, 0.5, 0.05, 0.05));
  sim->set_contact(1, 1, PairParams::given(2e4, 2e3, 0.5));
  test::pour_pile(*sim);
  sim->add_large_sphere({{0.15, 0.15, 0.35}, {0.1, 0, -2.0}, {}, 0.05, 1.0, 1, false, 0.0});
  sim->step(500);
  return sim;
}

std::vector<double> full_state(const Simulation& sim) {
  std::vector<double> v = test::state_by_id(sim);
  for (const auto& b : sim.bodies())
    for (const Vec3d& q : {b.position, b.velocity, b.spin, b.force, b.torque})
      v.insert(v.end(), {q.x, q.y, q.z});
  return v;
}

std::size_t first_difference(const std::vector<double>& a, const std::vector<double>& b) {
  if (a.size() != b.size()) return 0;
  for (std::size_t k = 0; k < a.size(); ++k)
    if (std::memcmp(&a[k], &b[k], sizeof(double)) != 0) return k;
  return a.size();
}

TEST(Checkpoint, RoundTripContinuesBitwise) {
  for (int threads : {1, 2}) {
    auto sim = piling_bed(threads);
    const SimulationState st = sim->capture_state();
    sim->rebuild_now(Ordering::morton);  // what the restore does first
    ASSERT_FALSE(st.pair_history.empty());
    ASSERT_FALSE(st.wall_history.empty());
    ASSERT_FALSE(st.body_history.empty()) << "the rock has no shear history yet";
    const std::string bytes = encode_checkpoint(st, "{\"case\": \"test\"}");
    const Checkpoint cp = decode_checkpoint(bytes, "memory");
    EXPECT_EQ(cp.metadata, "{\"case\": \"test\"}");
    Simulation restored(cp.state, 3 - threads);  // the other thread count, too
    ASSERT_EQ(full_state(restored), full_state(*sim));
    sim->step(1500);
    restored.step(1500);
    const auto a = full_state(*sim), b = full_state(restored);
    EXPECT_EQ(first_difference(a, b), a.size()) << "threads " << threads;
    EXPECT_EQ(restored.steps(), sim->steps());
    EXPECT_EQ(restored.time(), sim->time());
    EXPECT_EQ(restored.rebuilds(), sim->rebuilds());
    EXPECT_GT(sim->rebuilds(), 3u);
    std::printf(
        "threads %d: %zu pair, %zu wall, %zu body histories; continued 1500 steps, %zu "
        "values bitwise equal\n",
        threads, st.pair_history.size(), st.wall_history.size(), st.body_history.size(), a.size());
  }
}

// sort_every: 0 keeps the particle order through rebuilds, 1 re-sorts at each (the default).
TEST(Checkpoint, SortEveryControlsTheMortonResorting) {
  for (const int every : {0, 1}) {
    auto sim = piling_bed(2);
    sim->set_sort_every(every);
    const std::vector<ParticleId> before(sim->particles().id.begin(), sim->particles().id.end());
    const auto rebuilds0 = sim->rebuilds();
    for (int k = 0; k < 2000 && sim->rebuilds() < rebuilds0 + 3; ++k) sim->step(10);
    ASSERT_GE(sim->rebuilds(), rebuilds0 + 3);
    const std::vector<ParticleId> after(sim->particles().id.begin(), sim->particles().id.end());
    if (every == 0)
      EXPECT_EQ(before, after);
    else
      EXPECT_NE(before, after);
  }
}

TEST(Checkpoint, DroppingTheShearHistoryChangesTheTrajectory) {
  // The round trip test can fail: without the histories the continuation differs.
  auto sim = piling_bed(1);
  SimulationState st = sim->capture_state();
  sim->rebuild_now(Ordering::morton);  // as the restore: only the histories differ
  st.pair_history.clear();
  Simulation restored(st);
  sim->step(200);
  restored.step(200);
  EXPECT_NE(full_state(restored), full_state(*sim));
}

// Taking a checkpoint midway (and writing it) leaves the run as it was: bitwise the state of a
// run that took none. Before: capture_state() forced a Morton rebuild (seen failing).
TEST(Checkpoint, TakingOneMidwayChangesNothing) {
  auto plain = piling_bed(2), checkpointed = piling_bed(2);
  plain->step(1000);
  checkpointed->step(500);
  const std::string bytes = encode_checkpoint(checkpointed->capture_state(), "midway");
  ASSERT_GT(bytes.size(), 1000u);
  checkpointed->step(500);
  const auto a = full_state(*plain), b = full_state(*checkpointed);
  EXPECT_EQ(first_difference(a, b), a.size());
  EXPECT_EQ(plain->rebuilds(), checkpointed->rebuilds());
}

TEST(Checkpoint, FileRoundTripIsAtomicAndExact) {
  auto sim = piling_bed(2);
  const auto dir = std::filesystem::temp_directory_path() / "dem_test_checkpoint";
  std::filesystem::create_directories(dir);
  const std::string path = (dir / "a.ckpt").string();
  write_checkpoint(path, sim->capture_state(), "meta");
  sim->rebuild_now(Ordering::morton);  // what the restore does first
  for (const auto& e : std::filesystem::directory_iterator(dir))
    EXPECT_EQ(e.path().filename().string().find(".tmp"), std::string::npos) << e.path();
  Simulation restored(read_checkpoint(path).state);
  sim->step(300);
  restored.step(300);
  EXPECT_EQ(full_state(restored), full_state(*sim));
}

// A process killed inside write_file_atomically leaves NAME.tmp.PID; the next run removes it
// (and only it: a live writer's temporary and ordinary files stay).
TEST(Checkpoint, StaleTemporariesOfDeadWritersAreRemoved) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("dem_test_tmp_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "sub");
  const pid_t dead = ::fork();
  if (dead == 0) ::_exit(0);
  ::waitpid(dead, nullptr, 0);
  const auto touch = [&](const fs::path& p) { std::ofstream(p) << "x"; };
  const std::string stale = "impact_1.csv.tmp." + std::to_string(dead);
  touch(dir / stale);
  touch(dir / ("summary.json.tmp." + std::to_string(::getppid())));  // its writer still runs
  touch(dir / "impact_1.csv");
  touch(dir / "notes.tmp.txt");
  touch(dir / "sub" / stale);  // another folder: not this call's business
  EXPECT_EQ(remove_stale_temporaries(dir.string()), 1);
  EXPECT_FALSE(fs::exists(dir / stale));
  EXPECT_TRUE(fs::exists(dir / ("summary.json.tmp." + std::to_string(::getppid()))));
  EXPECT_TRUE(fs::exists(dir / "impact_1.csv"));
  EXPECT_TRUE(fs::exists(dir / "notes.tmp.txt"));
  EXPECT_TRUE(fs::exists(dir / "sub" / stale));
  EXPECT_EQ(remove_stale_temporaries((dir / "missing").string()), 0);
  fs::remove_all(dir);
}

void expect_refused(const std::string& bytes, const std::string& needle) {
  try {
    decode_checkpoint(bytes, "bad.ckpt");
    FAIL() << "accepted a bad checkpoint (expected: " << needle << ")";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("bad.ckpt"), std::string::npos) << m;
    EXPECT_NE(m.find(needle), std::string::npos) << m;
  }
}

TEST(Checkpoint, RefusesTruncatedCorruptAndForeignFiles) {
  auto sim = piling_bed(1);
  const std::string good = encode_checkpoint(sim->capture_state(), "meta");
  expect_refused(good.substr(0, 20), "too short");
  expect_refused(good.substr(0, good.size() / 2), "truncated");
  expect_refused(good + "x", "padded");
  std::string flipped = good;
  flipped[good.size() / 3] ^= 0x10;
  expect_refused(flipped, "checksum");
  std::string version = good;
  const auto future = std::uint8_t(kCheckpointVersion + 1);
  version[8] = char(future);
  expect_refused(version, "format version " + std::to_string(future) +
                              ", this build reads versions 1 to " +
                              std::to_string(kCheckpointVersion));
  std::string magic = good;
  magic[0] = 'X';
  expect_refused(magic, "not a dem checkpoint");
  expect_refused("hello, this is a text file and not a checkpoint at all", "not a dem checkpoint");
  // Past the checksum (as the fuzzer goes): an inconsistent structure is still refused.
  std::string lying = good;
  const std::uint64_t huge = ~0ull;
  std::memcpy(lying.data() + 32, &huge, 8);  // the metadata length
  try {
    decode_checkpoint(lying, "bad.ckpt", false);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("runs past the end"), std::string::npos) << e.what();
  }
}

// The law's policy travels with the state (format 6); a byte that names no choice is refused.
TEST(Checkpoint, TheLawsPolicyRoundTripsAndABadOneIsRefused) {
  auto sim = piling_bed(1);
  const std::string spec = encode_checkpoint(sim->capture_state(), "meta");
  sim->set_law(kLammpsLaw);
  const std::string lammps = encode_checkpoint(sim->capture_state(), "meta");
  EXPECT_EQ(decode_checkpoint(spec, "a.ckpt").state.table.law(), kSpecLaw);
  EXPECT_EQ(decode_checkpoint(lammps, "b.ckpt").state.table.law(), kLammpsLaw);
  // the three policy bytes are where the two files first differ past the header
  std::size_t at = 32;  // the header: magic, version, length, checksum
  while (at < spec.size() && spec[at] == lammps[at]) ++at;
  ASSERT_LT(at + 3, spec.size());
  EXPECT_EQ(std::string(lammps.data() + at, 3), std::string("\x01\x01\x01", 3));
  const char* what[] = {"normal-force rule", "friction cap", "spring-frame rule"};
  for (int k = 0; k < 3; ++k) {
    std::string bad = lammps;
    bad[at + std::size_t(k)] = 7;
    try {
      decode_checkpoint(bad, "bad.ckpt", false);
      FAIL() << what[k];
    } catch (const Error& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find(std::string("unknown ") + what[k] + " 7"), std::string::npos) << m;
      EXPECT_NE(m.find("bad.ckpt"), std::string::npos) << m;
    }
  }
}

TEST(Checkpoint, RestoreRefusesInconsistentState) {
  auto sim = piling_bed(1);
  SimulationState st = sim->capture_state();
  st.store.id[3] = st.store.id[4];
  EXPECT_THROW(Simulation{st}, Error);
  st = sim->capture_state();
  st.pair_history.push_back({5, 100000, 1, 0, 0});
  EXPECT_THROW(Simulation{st}, Error);
  st = sim->capture_state();
  st.store.radius.pop_back();
  EXPECT_THROW(Simulation{st}, Error);
}

}  // namespace
}  // namespace dem
