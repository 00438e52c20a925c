// Case files: every kind of bad input is refused before any work, with the file, the key, the
// line and what was expected; --set overrides are checked the same way; a refused run leaves
// the results already in its output directory untouched.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>

#include "cases/lib/case_file.hpp"
#include "cases/lib/prepare.hpp"
#include "engine/checkpoint.hpp"
#include "engine/errors.hpp"
#include "engine/files.hpp"

namespace fs = std::filesystem;

namespace dem::cases {
namespace {

const std::string kCases = DEM_TEST_CASES;

fs::path dir() {
  static const fs::path d = [] {
    const fs::path p = fs::temp_directory_path() / ("dem_case_files_" + std::to_string(::getpid()));
    fs::create_directories(p);
    fs::copy_file(kCases + "/tiny_bed.toml", p / "tiny_bed.toml",
                  fs::copy_options::overwrite_existing);
    return p;
  }();
  return d;
}

std::string write(const std::string& name, const std::string& text) {
  const fs::path p = dir() / name;
  std::ofstream(p) << text;
  return p.string();
}

// Prepared beds shared by the test processes of this build.
std::string cache_dir() {
  const fs::path p = fs::path(DEM_TEST_CACHE) / ("format-" + std::to_string(kCheckpointVersion));
  fs::create_directories(p);
  return p.string();
}

std::string base_case() {
  return read_file(kCases + "/tiny_impacts.toml");
}

std::string replaced(std::string s, const std::string& from, const std::string& to) {
  const auto at = s.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  return at == std::string::npos ? s : s.replace(at, from.size(), to);
}

// Expects load_impact_case to refuse the text, with every one of `needles` in the message.
void expect_refused(const std::string& text, const std::vector<std::string>& needles,
                    const std::vector<std::string>& set = {}) {
  const std::string path = write("case.toml", text);
  try {
    load_impact_case(path, set);
    FAIL() << "accepted; expected: " << needles.front();
  } catch (const Error& e) {
    const std::string m = e.what();
    for (const auto& n : needles)
      EXPECT_NE(m.find(n), std::string::npos) << "'" << n << "' not in: " << m;
  }
}

TEST(CaseFiles, TheExampleCaseLoads) {
  const auto cases = load_impact_case(write("case.toml", base_case()));
  ASSERT_EQ(cases.size(), 1u);
  EXPECT_EQ(cases[0].series.size(), 1u);
  EXPECT_EQ(cases[0].series[0].points.size(), 3u);
  EXPECT_EQ(cases[0].bed.spec.count, 1800u);
}

TEST(CaseFiles, UnknownKeyNamesFileLineAndKey) {
  expect_refused(replaced(base_case(), "friction = 0.5", "friction = 0.5\nfrction = 0.4"),
                 {"case.toml:12:", "'contact.frction'", "unknown key"});
}

TEST(CaseFiles, WrongType) {
  expect_refused(replaced(base_case(), "local_damping = 0.01", "local_damping = \"low\""),
                 {"case.toml:", "'contact.local_damping'", "expected a number", "got a string"});
}

TEST(CaseFiles, MissingRequiredValue) {
  expect_refused(replaced(base_case(), "radius = 0.06\n", ""),
                 {"missing required key 'rock.radius'"});
}

TEST(CaseFiles, ImpossibleValues) {
  expect_refused(replaced(base_case(), "local_damping = 0.01", "local_damping = -0.2"),
                 {"'contact.local_damping'", "expected a number in [0"});
  expect_refused(replaced(base_case(), "[run]", "[run]\ntime_step = 0"),
                 {"'run.time_step'", "must be positive"});
  expect_refused(replaced(base_case(), "[run]", "[run]\ntime_step = -1e-5"), {"'run.time_step'"});
  expect_refused(replaced(base_case(), "[run]", "[run]\ntime_step = 1e-3"),
                 {"'run.time_step'", "above the stability limit", "force_time_step"});
  EXPECT_NO_THROW(load_impact_case(
      write("case.toml",
            replaced(base_case(), "[run]", "[run]\ntime_step = 1e-3\nforce_time_step = true"))));
  expect_refused(replaced(base_case(), "radius = 0.06", "radius = 0.3"),
                 {"'rock.radius'", "does not fit the box"});
  expect_refused(replaced(base_case(), "points = [[0, 0], [0, 0], [0, 0]]", "points = [[0.3, 0]]"),
                 {"'series[0].points'", "outside the bed"});
  expect_refused(replaced(base_case(), "heights = [2.0]", "heights = [-5]"), {"'heights'"});
  expect_refused(replaced(base_case(), "damping = \"local\"", "damping = \"sticky\""),
                 {"'contact.damping'", "expected one of \"local\", \"viscous\", \"none\""});
}

TEST(CaseFiles, ModelOptionsOfTheReadings) {  // rock damping, sand-rock rule, settling
  const std::string text = base_case();
  const std::vector<std::string> ok = {"rock.local_damping=0.4", "contact.rock_stiffness=facet",
                                       "run.settle_damping=0.7", "run.settle_ratio=1e-3"};
  const ImpactCase c = load_impact_case(write("case.toml", text), ok).front();
  EXPECT_DOUBLE_EQ(c.rock.local_damping, 0.4);
  EXPECT_EQ(c.contact.rock_stiffness, "facet");
  EXPECT_DOUBLE_EQ(c.run.settle_damping, 0.7);
  EXPECT_DOUBLE_EQ(c.run.settle_ratio, 1e-3);
  EXPECT_LT(load_impact_case(write("case.toml", text)).front().run.settle_damping, 0.0);
  const ImpactCase e = load_impact_case(write("case.toml", text),
                                        {"contact.rock_stiffness=estar", "contact.rock_estar=60e6"})
                           .front();
  EXPECT_DOUBLE_EQ(e.contact.rock_estar, 60e6);
  // a different reading is a different impact: the keys differ
  EXPECT_NE(c.settings_key(), load_impact_case(write("case.toml", text)).front().settings_key());
  expect_refused(text, {"--set rock.local_damping", "expected a number in [0"},
                 {"rock.local_damping=1.5"});
  expect_refused(text, {"--set contact.rock_stiffness", "\"ball\", \"facet\", \"estar\""},
                 {"contact.rock_stiffness=cube"});
  expect_refused(text, {"'contact.rock_estar'", "needs the modulus"},
                 {"contact.rock_stiffness=estar"});
  expect_refused(text, {"--set contact.rock_estar", "only with"}, {"contact.rock_estar=1e7"});
  expect_refused(text, {"--set run.settle_damping", "[0, 0.99]"}, {"run.settle_damping=2"});
}

TEST(CaseFiles, TheLawsPolicyIsAPresetOrEachChoice) {
  const std::string text = base_case();
  const ContactModel spec = load_impact_case(write("case.toml", text)).front().contact;
  EXPECT_EQ(spec.law, kSpecLaw);
  const ImpactCase lammps = load_impact_case(write("case.toml", text), {"contact.law=lammps"})[0];
  EXPECT_EQ(lammps.contact.law, kLammpsLaw);
  // a preset and one choice changed back; each choice alone
  const ContactModel mixed =
      load_impact_case(write("case.toml", text),
                       {"contact.law=lammps", "contact.normal_force=compressive"})[0]
          .contact;
  EXPECT_EQ(mixed.law, (LawPolicy{NormalForce::compressive, FrictionCap::damped_total,
                                  SpringFrame::above_round_off}));
  const ContactModel cap =
      load_impact_case(write("case.toml", text), {"contact.friction_cap=damped-total"})[0].contact;
  EXPECT_EQ(cap.law, (LawPolicy{NormalForce::compressive, FrictionCap::damped_total,
                                SpringFrame::every_step}));
  // another law is another impact; the spec's keeps the keys made before the option existed
  EXPECT_NE(lammps.settings_key(), load_impact_case(write("case.toml", text))[0].settings_key());
  EXPECT_EQ(load_impact_case(write("case.toml", text))[0].settings_key().find("compressive"),
            std::string::npos);
  expect_refused(text, {"--set contact.law", "\"spec\", \"lammps\""}, {"contact.law=pfc"});
  expect_refused(text, {"--set contact.friction_cap", "\"elastic-spring\", \"damped-total\""},
                 {"contact.friction_cap=total"});
  expect_refused(text, {"--set contact.spring_frame", "\"every-step\", \"above-round-off\""},
                 {"contact.spring_frame=never"});
}

TEST(CaseFiles, RollingResistanceBlockRockAndExpansionBed) {
  const std::string text = base_case();
  // rolling resistance: sand-sand and sand-wall, the rock's defaulting to it; another impact
  const ImpactCase plain = load_impact_case(write("case.toml", text))[0];
  EXPECT_EQ(plain.contact.rolling_friction, 0.0);
  const ImpactCase rolls =
      load_impact_case(write("case.toml", text), {"contact.rolling_friction=0.2"})[0];
  EXPECT_DOUBLE_EQ(rolls.contact.sand_rock_rolling(), 0.2);
  EXPECT_DOUBLE_EQ(
      load_impact_case(write("case.toml", text),
                       {"contact.rolling_friction=0.2", "contact.rock_rolling_friction=0.05"})[0]
          .contact.sand_rock_rolling(),
      0.05);
  EXPECT_NE(rolls.settings_key(), plain.settings_key());
  EXPECT_EQ(plain.settings_key().find("rolling"), std::string::npos) << "old keys stay valid";
  const ContactTable t = contact_table(rolls.contact);
  EXPECT_DOUBLE_EQ(t(kSand, kSand).rolling_friction, 0.2);
  EXPECT_DOUBLE_EQ(t(kSand, kWall).rolling_friction, 0.2);
  EXPECT_DOUBLE_EQ(t(kSand, kRock).rolling_friction, 0.2);
  EXPECT_EQ(t(kWall, kRock).rolling_friction, 0.0);
  expect_refused(text, {"--set contact.rolling_friction", "[0, 10]"},
                 {"contact.rolling_friction=-1"});
  expect_refused(text, {"contact.rolling_friction", "the spec's law only"},
                 {"contact.rolling_friction=0.1", "contact.law=lammps"});
  // the rock as a block of pebbles: its volume's sphere radius, its mass from the density
  const std::string block = replaced(
      text, "radius = 0.06", "shape = \"block\"\nblock = [0.1, 0.08, 0.06]\npebble_radius = 0.02");
  const ImpactCase b = load_impact_case(write("case.toml", block))[0];
  EXPECT_EQ(b.rock.shape, "block");
  EXPECT_NEAR(4.0 / 3.0 * M_PI * std::pow(b.rock.radius, 3), 0.1 * 0.08 * 0.06, 1e-15);
  EXPECT_NEAR(b.rock.rock_mass(), 2187 * 0.1 * 0.08 * 0.06, 1e-9);
  const auto pebbles = b.rock.pebble_offsets();
  EXPECT_EQ(pebbles.size(), 3u * 2u * 2u);  // 0.06/0.04 -> 3, 0.04/0.04 -> 2, 0.02/0.04 -> 2
  for (const Vec3d& o : pebbles) {          // inside the block
    EXPECT_LE(std::abs(o.x) + 0.02, 0.05 + 1e-15);
    EXPECT_LE(std::abs(o.y) + 0.02, 0.04 + 1e-15);
    EXPECT_LE(std::abs(o.z) + 0.02, 0.03 + 1e-15);
  }
  EXPECT_NE(b.settings_key(), plain.settings_key());
  expect_refused(replaced(block, "shape = \"block\"", "shape = \"block\"\nradius = 0.05"),
                 {"'rock.radius'", "give block"});
  expect_refused(replaced(block, "pebble_radius = 0.02", "pebble_radius = 0.04"),
                 {"'rock.pebble_radius'", "wider than the block"});
  expect_refused(replaced(block, "block = [0.1, 0.08, 0.06]", "block = [0.1, 0.08]"),
                 {"'rock.block'"});
  expect_refused(replaced(text, "radius = 0.06", "radius = 0.06\npebble_radius = 0.01"),
                 {"'rock.pebble_radius'", "only with shape"});
}

TEST(CaseFiles, ExpansionPreparationKeys) {
  const std::string bed = read_file(kCases + "/tiny_bed.toml");
  const std::string expansion =
      replaced(bed, "[preparation]",
               "[preparation]\nmethod = \"expansion\"\ninitial_scale = 0.6\nexpansion_stages = 4");
  write("tiny_bed.toml", expansion);
  const BedCase e = load_impact_case(write("case.toml", base_case()))[0].bed;
  EXPECT_EQ(e.method, "expansion");
  EXPECT_DOUBLE_EQ(e.initial_scale, 0.6);
  EXPECT_EQ(e.expansion_stages, 4);
  write("tiny_bed.toml", bed);
  const BedCase l = load_impact_case(write("case.toml", base_case()))[0].bed;
  EXPECT_NE(e.key(), l.key());
  EXPECT_EQ(l.key().find("expansion"), std::string::npos) << "old keys stay valid";
  write("tiny_bed.toml", replaced(bed, "[preparation]", "[preparation]\ninitial_scale = 0.6"));
  expect_refused(base_case(), {"'preparation.initial_scale'", "only with method"});
  write("tiny_bed.toml",
        replaced(bed, "[preparation]", "[preparation]\nmethod = \"expansion\"\ninitial_scale = 2"));
  expect_refused(base_case(), {"'preparation.initial_scale'"});
  write("tiny_bed.toml", bed);
}

TEST(CaseFiles, BedFileErrorsNameTheBedFile) {
  const std::string bed = read_file(kCases + "/tiny_bed.toml");
  auto refused_bed = [&](const std::string& text, const std::vector<std::string>& needles) {
    write("bad_bed.toml", text);
    expect_refused(replaced(base_case(), "tiny_bed.toml", "bad_bed.toml"), needles);
  };
  refused_bed(replaced(bed, "radius = [0.012, 0.018]", "radius = [-0.01, 0.018]"),
              {"bad_bed.toml:", "'bed.radius'"});
  refused_bed(replaced(bed, "radius = [0.012, 0.018]", "radius = [0.02, 0.018]"),
              {"bad_bed.toml:", "rmin > rmax"});
  refused_bed(replaced(bed, "target_porosity = 0.35", "target_porosity = 1.2"),
              {"'bed.target_porosity'"});
  refused_bed(replaced(bed, "target_porosity = 0.35", "target_porosity = 0"),
              {"'bed.target_porosity'"});
  refused_bed(replaced(bed, "count = 1800", "count = 180000"), {"'bed.count'", "cannot fit"});
  refused_bed(replaced(bed, "[bed]", "[bed]\ncolour = \"red\""), {"'bed.colour'", "unknown key"});
}

TEST(CaseFiles, SyntaxErrorHasLineAndColumn) {
  expect_refused(replaced(base_case(), "friction = 0.5", "friction = = 0.5"), {"case.toml:11:"});
}

TEST(CaseFiles, SetOverridesAreCheckedTheSameWay) {
  const std::string text = base_case();
  const auto ok =
      load_impact_case(write("case.toml", text), {"heights=[1, 3]", "contact.friction=0.3"});
  EXPECT_EQ(ok[0].run.heights, (std::vector<double>{1, 3}));
  EXPECT_EQ(ok[0].contact.friction, 0.3);
  expect_refused(text, {"--set contact.frction", "unknown key"}, {"contact.frction=0.3"});
  expect_refused(text, {"--set run.time_step", "must be positive"}, {"run.time_step=0"});
  expect_refused(text, {"--set heights", "expected a list of numbers"}, {"heights=50"});
  expect_refused(text, {"--set bed.count"}, {"bed.count=-4"});
  expect_refused(text, {"expected key=value"}, {"heights"});
}

TEST(CaseFiles, SweepGivesOneCasePerCombinationEachChecked) {
  const std::string text =
      base_case() +
      "\n[sweep]\n\"contact.friction\" = [0.3, 0.5]\n\"contact.damping\" = [\"local\", \"none\"]\n";
  const auto cases = load_impact_case(write("case.toml", text));
  ASSERT_EQ(cases.size(), 4u);
  int seen = 0;
  for (const auto& c : cases) {
    const std::string want = "contact.damping=\"" + c.contact.damping + "\"";
    EXPECT_NE(c.variant.find(want), std::string::npos) << c.variant;
    EXPECT_NE(
        c.variant.find(c.contact.friction == 0.3 ? "contact.friction=0.3" : "contact.friction=0.5"),
        std::string::npos)
        << c.variant;
    seen |= (c.contact.friction == 0.3 ? 1 : 2) << (c.contact.damping == "local" ? 0 : 2);
  }
  EXPECT_EQ(seen, 15);
  expect_refused(base_case() + "\n[sweep]\n\"contact.friction\" = [0.3, -1]\n",
                 {"sweep contact.friction", "sweep combination contact.friction=-1"});
}

TEST(CaseFiles, ARefusedRunChangesNoEarlierResult) {
  const fs::path out = dir() / "out";
  const std::string dem = DEM_BINARY;
  const std::string common = " --quiet --no-figures --cache " + cache_dir() + " --out " +
                             out.string() + " > /dev/null 2>&1";
  const std::string path =
      write("good.toml", replaced(base_case(), "tiny_bed.toml", "tiny_bed.toml"));
  ASSERT_EQ(std::system((dem + " run " + path + " --set heights=[1]" + common).c_str()), 0);
  std::map<std::string, std::pair<std::string, fs::file_time_type>> before;
  for (const auto& e : fs::recursive_directory_iterator(out))
    if (e.is_regular_file())
      before[e.path().string()] = {read_file(e.path().string()), e.last_write_time()};
  ASSERT_GT(before.size(), 5u);
  std::string corrupt_bytes =
      read_file(fs::directory_iterator(out / "impacts")->path().string() + "/state.ckpt");
  corrupt_bytes[corrupt_bytes.size() / 2] ^= 0x40;  // one flipped bit: the checksum catches it
  const std::string corrupt = write("corrupt.ckpt", corrupt_bytes);
  for (const std::string& bad : std::vector<std::string>{
           " --set run.time_step=-1", " --set contact.frction=1", " --set heights=[0]",
           " --set run.time_step=1e-3", " --set bed.radius=[0.02,0.01]", " --set rock.radius=0.4",
           " --set series.0.points=[[1,0]]", " --bed /nonexistent.ckpt", " --bed " + corrupt}) {
    const int rc = std::system((dem + " run " + path + bad + common).c_str());
    EXPECT_EQ(WEXITSTATUS(rc), 2) << bad;
  }
  write("broken.toml", "name = \"x\"\nbed = \"tiny_bed.toml\"\n[contact]\nestar = \"big\"\n");
  EXPECT_EQ(
      WEXITSTATUS(std::system((dem + " run " + (dir() / "broken.toml").string() + common).c_str())),
      2);
  std::size_t after = 0;
  for (const auto& e : fs::recursive_directory_iterator(out))
    if (e.is_regular_file()) {
      ++after;
      const auto it = before.find(e.path().string());
      ASSERT_NE(it, before.end()) << "new file " << e.path();
      EXPECT_EQ(read_file(e.path().string()), it->second.first) << e.path();
      EXPECT_EQ(e.last_write_time(), it->second.second) << e.path();
    }
  EXPECT_EQ(after, before.size());
}

// Usage errors exit 2 like every other input error (CLI11 returned 109 for an unknown subcommand
// and its own codes for the rest); --help exits 0.
TEST(CommandLine, UsageErrorsExitTwoAndHelpZero) {
  const std::string dem = DEM_BINARY;
  for (const char* bad : {" frobnicate", " run", " run --no-such-option x.toml",
                          " bench --steps many", " prepare a.toml b.toml", " --threads 2"}) {
    const int rc = std::system((dem + bad + " > /dev/null 2>&1").c_str());
    EXPECT_EQ(WEXITSTATUS(rc), 2) << bad;
  }
  for (const char* help : {" --help", " run --help", " calibrate -h"})
    EXPECT_EQ(WEXITSTATUS(std::system((dem + help + " > /dev/null 2>&1").c_str())), 0) << help;
}

TEST(CaseFiles, UnstableRunStopsWithAMessageAndALastCheckpoint) {
  // A forced time step far above the limit: the guard stops the run with the step, the particle
  // and the cause, writes the last state, and the results finished before stay as they were.
  const fs::path out = dir() / "unstable";
  const std::string dem = DEM_BINARY;
  const std::string common =
      " --quiet --no-figures --cache " + cache_dir() + " --out " + out.string();
  const std::string path = write("unstable.toml", base_case());
  ASSERT_EQ(
      std::system(
          (dem + " run " + path + " --set heights=[1]" + common + " > /dev/null 2>&1").c_str()),
      0);
  std::map<std::string, std::string> before;
  for (const auto& e : fs::recursive_directory_iterator(out))
    if (e.is_regular_file()) before[e.path().string()] = read_file(e.path().string());
  const std::string log = (dir() / "unstable.log").string();
  const int rc =
      std::system((dem + " run " + path +
                   " --set heights=[2] --set run.time_step=2e-3 --set run.force_time_step=true" +
                   common + " > " + log + " 2>&1")
                      .c_str());
  EXPECT_EQ(WEXITSTATUS(rc), 4);  // finished, a series stopped on an unstable impact
  const std::string m = read_file(log);
  EXPECT_NE(m.find("unstable: at step"), std::string::npos) << m;
  EXPECT_NE(m.find("particle id"), std::string::npos) << m;
  EXPECT_NE(m.find("likely cause"), std::string::npos) << m;
  EXPECT_NE(m.find("failed.ckpt"), std::string::npos) << m;
  const auto at = m.find("the last state is in ");
  ASSERT_NE(at, std::string::npos) << m;
  const std::string ckpt = m.substr(at + 21, m.find(".ckpt", at) + 5 - at - 21);
  EXPECT_TRUE(fs::exists(ckpt)) << ckpt;
  EXPECT_GT(fs::file_size(ckpt), 1000u);
  // Every result of the earlier run is as it was (the new run writes its own summary.json,
  // which names the stopped series and the reason).
  for (const auto& [file, text] : before)
    if (fs::path(file).filename() != "summary.json") {
      EXPECT_EQ(read_file(file), text) << file;
    }
  EXPECT_NE(read_file((out / "summary.json").string()).find("\"failed\""), std::string::npos);
}

TEST(CaseFiles, CorruptCheckpointGivenAsBedIsRefused) {
  const std::string bad =
      write("bad.ckpt", "DEMCKPT\nthis is not a checkpoint at all, just text padding");
  const std::string dem = DEM_BINARY;
  const std::string log = (dir() / "log.txt").string();
  const int rc = std::system((dem + " run " + write("c.toml", base_case()) + " --quiet --bed " +
                              bad + " --out " + (dir() / "o2").string() + " > " + log + " 2>&1")
                                 .c_str());
  EXPECT_EQ(WEXITSTATUS(rc), 2);
  const std::string m = read_file(log);
  EXPECT_NE(m.find("bad.ckpt"), std::string::npos) << m;
  EXPECT_NE(m.find("checkpoint"), std::string::npos) << m;
}

}  // namespace
}  // namespace dem::cases
