// The inner pair list's incremental re-selection against the selection of every row: after a
// few grains' reference centres (or keep-all flags) are renewed, or a few grains are relisted
// in the outer list, selecting again only the rows they touch and taking the others over gives
// the same list as selecting every row at the same references: pair for pair, spring for
// spring, route for route.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "engine/sand_pairs.hpp"

namespace dem {
namespace {

constexpr double kSkin = 0.01, kInnerSkin = 0.002, kRmin = 0.01, kRmax = 0.02;
constexpr std::size_t kBlock = 64;

struct Grains {
  ParticleStore s;                   // the positions are the listed centres (the outer list's)
  AlignedVector<double> rx, ry, rz;  // the inner references
  AlignedVector<std::uint8_t> keep, renewed, moved;
  CellGrid grid;

  std::size_t size() const { return s.size(); }
  InnerSelection selection(bool incremental) const {
    return {{rx.data(), ry.data(), rz.data(), s.radius.data()},
            size(),
            kInnerSkin,
            keep.data(),
            incremental ? renewed.data() : nullptr,
            kBlock};
  }
  ListedCentres listed() const { return {s.x.data(), s.y.data(), s.z.data(), s.radius.data()}; }
};

// Grains packed at random (touching or nearly: many pairs within the skin), listed where they
// are, with their references there too.
Grains random_grains(std::size_t n, std::mt19937_64& rng) {
  Grains g;
  const Box box{{0, 0, 0}, {0.6, 0.6, 0.3}};
  std::uniform_real_distribution<double> ux(0, 0.6), uz(0, 0.3), ur(kRmin, kRmax);
  for (std::size_t k = 0; k < n; ++k) {
    g.s.x.push_back(ux(rng)), g.s.y.push_back(ux(rng)), g.s.z.push_back(uz(rng));
    g.s.radius.push_back(ur(rng));
  }
  g.rx = g.s.x, g.ry = g.s.y, g.rz = g.s.z;
  g.keep.assign(n, 0), g.renewed.assign(n, 0), g.moved.assign(n, 0);
  g.grid.configure(box, 2 * kRmax + kSkin, 1e9);
  g.grid.bin(g.s.x.data(), g.s.y.data(), g.s.z.data(), n);
  return g;
}

// The pairs of a list in pair order (where they lie in the arrays, the rooms' slack, may differ).
std::vector<std::size_t> pair_order(const SandPairs& pairs) {
  std::vector<std::size_t> order;
  pairs.for_each_pair([&](std::size_t k) { order.push_back(k); });
  return order;
}

void expect_same_lists(const SandPairs& a, const SandPairs& b, std::size_t n, int round) {
  ASSERT_EQ(a.size(), b.size()) << "round " << round;
  const std::vector<std::size_t> ka = pair_order(a), kb = pair_order(b);
  ASSERT_EQ(ka.size(), a.size()) << "round " << round;
  ASSERT_EQ(kb.size(), b.size()) << "round " << round;
  for (std::size_t m = 0; m < ka.size(); ++m) {
    const std::size_t x = ka[m], y = kb[m];
    ASSERT_EQ(a.i[x], b.i[y]) << "round " << round << " pair " << m;
    ASSERT_EQ(a.j[x], b.j[y]) << "round " << round << " pair " << m;
    EXPECT_EQ(a.shear_x[x], b.shear_x[y]) << "round " << round << " pair " << m;
    EXPECT_EQ(a.shear_y[x], b.shear_y[y]) << "round " << round << " pair " << m;
    EXPECT_EQ(a.shear_z[x], b.shear_z[y]) << "round " << round << " pair " << m;
    EXPECT_EQ(a.route(x), b.route(y)) << "round " << round << " pair " << m;
  }
  for (std::size_t p = 0; p < n; ++p) {  // each row where the list says, and its pairs p's
    ASSERT_EQ(a.row_end(p) - a.row_begin(p), b.row_end(p) - b.row_begin(p))
        << "round " << round << " row " << p;
    for (std::size_t k = a.row_begin(p); k < a.row_end(p); ++k)
      ASSERT_EQ(a.i[k], p) << "round " << round << " row " << p;
  }
  for (std::size_t p = 0; p <= n; ++p)
    ASSERT_EQ(a.slot_begin(p), b.slot_begin(p)) << "round " << round << " row " << p;
}

// Each block's reach (the lowest block with a pair whose j is in it) against the pairs: the
// gather of a block waits for the kernel on those blocks only (engine/parallel.hpp).
void expect_reach_of_pairs(const SandPairs& pairs, std::size_t n, const char* when) {
  const std::size_t block = pairs.block(), nb = (n + block - 1) / block;
  std::vector<std::uint32_t> want(nb);
  for (std::size_t b = 0; b < nb; ++b) want[b] = std::uint32_t(b);
  pairs.for_each_pair([&](std::size_t k) {
    std::uint32_t& reach = want[pairs.j[k] / block];
    reach = std::min(reach, std::uint32_t(pairs.i[k] / block));
  });
  bool below = false;  // (some block reached from below: the test can tell a wrong reach)
  for (std::size_t b = 0; b < nb; ++b) {
    ASSERT_EQ(pairs.block_reach()[b], want[b]) << when << ", block " << b << " of " << block;
    below = below || want[b] < b;
  }
  if (nb > 1) {
    EXPECT_TRUE(below) << when;
  }
}

// The lists of grains just listed, every row selected.
SandPairs built_lists(const Grains& g) {
  SandPairs pairs;
  pairs.build(g.grid, g.s, kSkin, g.selection(false), {});
  return pairs;
}

// Every pair a spring of its own, so that a spring carried to the wrong pair shows.
void wind_springs(SandPairs& pairs, int round) {
  std::size_t m = 0;  // (in pair order)
  pairs.for_each_pair([&](std::size_t k) {
    pairs.shear_x[k] = 1.0 + double(m), pairs.shear_y[k] = -double(round),
    pairs.shear_z[k] = 0.5 * double(m % 7);
    ++m;
  });
}

TEST(InnerSelection, RenewedReferencesGiveTheListOfAFullSelection) {
  std::mt19937_64 rng(17);
  Grains g = random_grains(3000, rng);
  const std::size_t n = g.size();
  SandPairs pairs = built_lists(g);
  ASSERT_GT(pairs.size(), n);  // a bed's worth of neighbours
  std::uniform_int_distribution<std::size_t> pick(0, n - 1);
  std::uniform_real_distribution<double> step(-kInnerSkin, kInnerSkin);
  std::size_t taken_over = 0;
  for (int round = 0; round < 8; ++round) {
    wind_springs(pairs, round);
    std::fill(g.renewed.begin(), g.renewed.end(), std::uint8_t(0));
    for (int c = 0; c < 80; ++c) {  // a reference moved (within the skin's reach) ...
      const std::size_t p = pick(rng);
      g.rx[p] = g.s.x[p] + step(rng), g.ry[p] = g.s.y[p] + step(rng), g.rz[p] = g.s.z[p];
      g.renewed[p] = 1;
    }
    for (int c = 0; c < 10; ++c) {  // ... and a flag turned
      const std::size_t p = pick(rng);
      g.keep[p] = std::uint8_t(1 - g.keep[p]), g.renewed[p] = 1;
    }
    SandPairs every_row = pairs;
    every_row.reselect(g.selection(false));
    pairs.reselect(g.selection(true));
    expect_same_lists(pairs, every_row, n, round);
    expect_reach_of_pairs(pairs, n, "a re-selection");
    taken_over += pairs.rows_taken_over();
  }
  EXPECT_GT(taken_over, 8 * n / 2);  // most rows were taken over, not selected again
}

TEST(InnerSelection, PartialRefreshGivesTheListOfAFullSelection) {
  std::mt19937_64 rng(23);
  Grains g = random_grains(3000, rng);
  const std::size_t n = g.size();
  SandPairs pairs = built_lists(g);
  std::uniform_int_distribution<std::size_t> pick(0, n - 1);
  std::uniform_real_distribution<double> step(-0.5 * kSkin, 0.5 * kSkin);
  std::size_t taken_over = 0;
  for (int round = 0; round < 8; ++round) {
    wind_springs(pairs, round);
    std::fill(g.renewed.begin(), g.renewed.end(), std::uint8_t(0));
    std::fill(g.moved.begin(), g.moved.end(), std::uint8_t(0));
    for (int c = 0; c < 60; ++c) {  // relisted where they moved to, references with them
      const std::size_t p = pick(rng);
      g.s.x[p] += step(rng), g.s.y[p] += step(rng), g.s.z[p] += step(rng);
      g.rx[p] = g.s.x[p], g.ry[p] = g.s.y[p], g.rz[p] = g.s.z[p];
      g.moved[p] = g.renewed[p] = 1;
    }
    for (int c = 0; c < 20; ++c) {  // others' references renewed without a relisting
      const std::size_t p = pick(rng);
      g.rx[p] = g.s.x[p] + 0.2 * step(rng), g.renewed[p] = 1;
    }
    g.grid.bin(g.s.x.data(), g.s.y.data(), g.s.z.data(), n);
    SandPairs every_row = pairs;
    every_row.refresh(g.grid, g.listed(), g.moved.data(), kSkin, g.selection(false));
    pairs.refresh(g.grid, g.listed(), g.moved.data(), kSkin, g.selection(true));
    expect_same_lists(pairs, every_row, n, round);
    expect_reach_of_pairs(pairs, n, "a partial refresh");
    taken_over += pairs.rows_taken_over();
    // and the outer list is the one a search of every grain at the listed centres finds
    const SandPairs searched = built_lists(g);
    ASSERT_EQ(pairs.candidate_count(), searched.candidate_count()) << "round " << round;
    ASSERT_EQ(pairs.size(), searched.size()) << "round " << round;
    const std::vector<std::size_t> kp = pair_order(pairs), ks = pair_order(searched);
    for (std::size_t m = 0; m < kp.size(); ++m)
      ASSERT_TRUE(pairs.i[kp[m]] == searched.i[ks[m]] && pairs.j[kp[m]] == searched.j[ks[m]])
          << round << " " << m;
  }
  EXPECT_GT(taken_over, 8 * n / 2);
}

// The outer pairs of a list, row by row.
std::vector<std::pair<std::uint32_t, std::uint32_t>> candidates_of(const SandPairs& pairs) {
  std::vector<std::pair<std::uint32_t, std::uint32_t>> c;
  pairs.for_each_candidate(
      [&](std::size_t p, std::uint32_t q) { c.emplace_back(std::uint32_t(p), q); });
  return c;
}

// The outer list lies in rooms per block too: a partial refresh rewrites the blocks whose rows
// change in their rooms, and lays every block out again where one outgrows its room (here: a
// block's grains drawn into a small cube, each then near all the others). Either way the outer
// and inner lists are those a search of every grain at the listed centres gives.
// The grains in the order of x: each block a slab, its rows' partners in a few blocks (as in
// a Morton order: the blocks that list no flagged partner are skipped, and their masks matter).
Grains sorted_by_x(Grains g) {
  const std::size_t n = g.size();
  std::vector<std::size_t> order(n);
  std::iota(order.begin(), order.end(), std::size_t(0));
  std::sort(order.begin(), order.end(),
            [&](std::size_t a, std::size_t b) { return g.s.x[a] < g.s.x[b]; });
  auto permute = [&](AlignedVector<double>& v) {
    AlignedVector<double> w(n);
    for (std::size_t k = 0; k < n; ++k) w[k] = v[order[k]];
    v.swap(w);
  };
  for (auto* v : {&g.s.x, &g.s.y, &g.s.z, &g.s.radius}) permute(*v);
  g.rx = g.s.x, g.ry = g.s.y, g.rz = g.s.z;
  g.grid.bin(g.s.x.data(), g.s.y.data(), g.s.z.data(), n);
  return g;
}

void expect_refreshes_as_searched(bool slabs) {
  std::mt19937_64 rng(29);
  Grains g = slabs ? sorted_by_x(random_grains(3000, rng)) : random_grains(3000, rng);
  const std::size_t n = g.size();
  SandPairs pairs = built_lists(g);
  // moved grains: anywhere, or (slabs) in a window of three blocks
  std::uniform_int_distribution<std::size_t> pick(0, n - 1), window(0, n / kBlock - 3),
      in_window(0, 3 * kBlock - 1);
  std::uniform_real_distribution<double> step(-0.5 * kSkin, 0.5 * kSkin), in_cube(0.0, 0.06);
  // rounds 40 and 41: a grain of the last block visits one of the second block (its row lists
  // it: the block's partner blocks change) and goes home again (the row drops it: only the
  // block's new partner blocks lead flag_partners to it)
  const std::size_t visitor = n - 10, host = kBlock + 5;
  const double home[3] = {g.s.x[visitor], g.s.y[visitor], g.s.z[visitor]};
  for (int round = 0; round < 42; ++round) {
    std::fill(g.renewed.begin(), g.renewed.end(), std::uint8_t(0));
    std::fill(g.moved.begin(), g.moved.end(), std::uint8_t(0));
    auto relist = [&](std::size_t p) {
      g.rx[p] = g.s.x[p], g.ry[p] = g.s.y[p], g.rz[p] = g.s.z[p];
      g.moved[p] = g.renewed[p] = 1;
    };
    const bool crowd = round % 10 == 9;  // rounds 9, 19, ...: one block's grains crowded
    if (round >= 40) {
      const double gap = g.s.radius[host] + g.s.radius[visitor] + 0.5 * kSkin;
      g.s.x[visitor] = round == 40 ? g.s.x[host] : home[0];
      g.s.y[visitor] = round == 40 ? g.s.y[host] + gap : home[1];
      g.s.z[visitor] = round == 40 ? g.s.z[host] : home[2];
      relist(visitor);
    } else if (crowd) {
      const std::size_t b = std::size_t(round) % (n / kBlock);  // (the block `crowded` below)
      const double cx = 0.05 + 0.1 * (round % 5), cy = 0.3, cz = 0.15;
      for (std::size_t p = b * kBlock; p < std::min(n, (b + 1) * kBlock); ++p) {
        g.s.x[p] = cx + in_cube(rng), g.s.y[p] = cy + in_cube(rng), g.s.z[p] = cz + in_cube(rng);
        relist(p);
      }
    } else {
      const std::size_t first = window(rng) * kBlock;
      for (int c = 0; c < 40; ++c) {
        const std::size_t p = slabs ? std::min(n - 1, first + in_window(rng)) : pick(rng);
        g.s.x[p] += step(rng), g.s.y[p] += step(rng), g.s.z[p] += step(rng);
        relist(p);
      }
    }
    g.grid.bin(g.s.x.data(), g.s.y.data(), g.s.z.data(), n);
    const std::size_t crowded = std::size_t(round) % (n / kBlock);
    auto rows_of_crowded = [&](const SandPairs& list) {
      std::size_t c = 0;
      list.for_each_candidate([&](std::size_t p, std::uint32_t) { c += p / kBlock == crowded; });
      return c;
    };
    const std::size_t before = rows_of_crowded(pairs);
    pairs.refresh(g.grid, g.listed(), g.moved.data(), kSkin, g.selection(true));
    const SandPairs searched = built_lists(g);
    ASSERT_EQ(candidates_of(pairs), candidates_of(searched)) << "round " << round;
    ASSERT_EQ(pairs.candidate_count(), searched.candidate_count()) << "round " << round;
    if (crowd) {  // the crowded block outgrew its room (an eighth and 64 pairs of slack, whole
                  // lines of 16)
      EXPECT_GT(rows_of_crowded(pairs), before + before / 8 + 64 + 16) << "round " << round;
    }
    const std::vector<std::size_t> kp = pair_order(pairs), ks = pair_order(searched);
    ASSERT_EQ(kp.size(), ks.size()) << "round " << round;
    for (std::size_t m = 0; m < kp.size(); ++m)
      ASSERT_TRUE(pairs.i[kp[m]] == searched.i[ks[m]] && pairs.j[kp[m]] == searched.j[ks[m]])
          << round << " " << m;
    expect_reach_of_pairs(pairs, n, "a partial refresh");
  }
}

TEST(OuterList, BlocksRewrittenInTheirRoomsOrLaidOutAgainAreWhatASearchFinds) {
  expect_refreshes_as_searched(false);
}

TEST(OuterList, InSlabsTheBlocksWithNoFlaggedPartnerAreSkippedAsSearched) {
  expect_refreshes_as_searched(true);
}

// A list re-selected in place, its rows shifted within their blocks' rooms, or laid out again
// where a block outgrows its room or the blocks change size: it is the list a selection from
// scratch gives (pair for pair, route for route) with every spring of a pair that stayed carried
// to it (the shear spring's x and, with rolling resistance, the rolling spring's), none to a new
// one.
using Springs = std::map<std::pair<std::uint32_t, std::uint32_t>, std::pair<double, double>>;
Springs springs_of(const SandPairs& pairs) {
  Springs s;
  pairs.for_each_pair([&](std::size_t k) {
    s[{pairs.i[k], pairs.j[k]}] = {pairs.shear_x[k], pairs.rolling() ? pairs.roll_x[k] : 0.0};
  });
  return s;
}
void wind_all_springs(SandPairs& pairs, int round) {
  wind_springs(pairs, round);
  if (pairs.rolling())
    pairs.for_each_pair([&](std::size_t k) { pairs.roll_x[k] = 0.25 * pairs.shear_x[k] + 1.0; });
}
void expect_list_with_springs(const SandPairs& got, const SandPairs& fresh, const Springs& before,
                              std::size_t n, const std::string& when) {
  ASSERT_EQ(got.size(), fresh.size()) << when;
  const std::vector<std::size_t> kg = pair_order(got), kf = pair_order(fresh);
  std::size_t carried = 0;
  for (std::size_t m = 0; m < kg.size(); ++m) {
    const std::size_t x = kg[m], y = kf[m];
    ASSERT_EQ(got.i[x], fresh.i[y]) << when << ", pair " << m;
    ASSERT_EQ(got.j[x], fresh.j[y]) << when << ", pair " << m;
    ASSERT_EQ(got.route(x), fresh.route(y)) << when << ", pair " << m;
    const auto it = before.find({got.i[x], got.j[x]});
    const std::pair<double, double> want = it == before.end() ? std::pair{0.0, 0.0} : it->second;
    ASSERT_EQ(got.shear_x[x], want.first) << when << ", pair " << m;
    if (got.rolling()) {
      ASSERT_EQ(got.roll_x[x], want.second) << when << ", pair " << m;
    }
    carried += it != before.end();
  }
  EXPECT_GT(carried, got.size() / 2) << when;
  for (std::size_t p = 0; p <= n; ++p) ASSERT_EQ(got.slot_begin(p), fresh.slot_begin(p)) << when;
}

TEST(InnerSelection, RowsShiftedInTheirRoomsOrLaidOutAgainKeepTheirSprings) {
  for (const bool rolling : {false, true}) {
    const std::string with = rolling ? " (rolling springs)" : "";
    std::mt19937_64 rng(23);
    Grains g = random_grains(3000, rng);
    const std::size_t n = g.size();
    SandPairs pairs = built_lists(g);
    pairs.set_rolling(rolling);
    auto fresh = [&](std::size_t block) {
      InnerSelection sel = g.selection(false);
      sel.block = block;
      SandPairs f;
      f.build(g.grid, g.s, kSkin, sel, {});
      return f;
    };
    // 1. A few rows of every block grow or shrink (references moved): shifted in place.
    wind_all_springs(pairs, 1);
    Springs before = springs_of(pairs);
    const std::size_t later = pairs.block_begin(6);
    std::uniform_int_distribution<std::size_t> pick(0, n - 1);
    std::uniform_real_distribution<double> step(-2 * kInnerSkin, 2 * kInnerSkin);
    for (int c = 0; c < 150; ++c) {
      const std::size_t p = pick(rng);
      g.rx[p] += step(rng), g.ry[p] += step(rng), g.renewed[p] = 1;
    }
    pairs.reselect(g.selection(true));
    EXPECT_EQ(pairs.block_begin(6), later) << with;  // (in place: the rooms stay)
    expect_list_with_springs(pairs, fresh(kBlock), before, n, "in place" + with);
    // 2. Every row of block 5 takes all its outer pairs: the block outgrows its room.
    wind_all_springs(pairs, 2);
    before = springs_of(pairs);
    std::fill(g.renewed.begin(), g.renewed.end(), std::uint8_t(0));
    const std::size_t room = pairs.block_begin(6) - pairs.block_begin(5);
    for (std::size_t p = 5 * kBlock; p < 6 * kBlock; ++p) g.keep[p] = g.renewed[p] = 1;
    pairs.reselect(g.selection(true));
    ASSERT_GT(pairs.block_end(5) - pairs.block_begin(5), room) << with;  // (outgrown)
    EXPECT_NE(pairs.block_begin(6), later) << with;                      // laid out again
    expect_list_with_springs(pairs, fresh(kBlock), before, n, "laid out again" + with);
    // 3. And back: the block shrinks in its new room.
    wind_all_springs(pairs, 3);
    before = springs_of(pairs);
    std::fill(g.renewed.begin(), g.renewed.end(), std::uint8_t(0));
    for (std::size_t p = 5 * kBlock; p < 6 * kBlock; ++p) g.keep[p] = 0, g.renewed[p] = 1;
    pairs.reselect(g.selection(true));
    expect_list_with_springs(pairs, fresh(kBlock), before, n, "shrunk back" + with);
    expect_reach_of_pairs(pairs, n, "after the re-selections in place");
    // 4. Blocks of another size (every row selected: the rooms are laid out for the new blocks).
    for (const std::size_t block : {std::size_t(100), std::size_t(7)}) {
      wind_all_springs(pairs, 4);
      before = springs_of(pairs);
      InnerSelection sel = g.selection(true);
      sel.block = block;
      pairs.reselect(sel);
      ASSERT_EQ(pairs.block(), block) << with;
      expect_list_with_springs(pairs, fresh(block), before, n,
                               "blocks of " + std::to_string(block) + with);
    }
  }
}

// The slots against one serial pass in pair order: each block's pairs whose j lies beyond the
// block counted per j, then given j's slots in pair order; the lists' own slots, made by the
// builder and kept through its re-selections, must be these. Block sizes giving one block, a
// last partial block and single-particle blocks.
TEST(Slots, AreThoseOfOneSerialPassInPairOrder) {
  std::mt19937_64 rng(5);
  const Grains g = random_grains(3000, rng);
  const std::size_t n = g.size();
  for (const std::size_t block : {4096, 64, 100, 7, 1, 2}) {
    InnerSelection sel = g.selection(false);
    sel.block = block;
    SandPairs pairs;
    pairs.build(g.grid, g.s, kSkin, sel, {});
    std::vector<std::uint32_t> begin(n + 1, 0);
    std::vector<std::uint32_t> route(pairs.storage(), kLocal);
    auto crossing = [&](auto&& f) {  // the pairs whose j is beyond i's block, in pair order
      for (std::size_t p0 = 0; p0 < n; p0 += block) {
        const std::size_t p1 = std::min(n, p0 + block), b = p0 / block;
        ASSERT_EQ(pairs.block_begin(b), pairs.row_begin(p0));
        ASSERT_EQ(pairs.block_end(b), pairs.row_end(p1 - 1));
        for (std::size_t k = pairs.block_begin(b); k < pairs.block_end(b); ++k)
          if (pairs.j[k] >= p1) f(k);
      }
    };
    crossing([&](std::size_t k) { ++begin[pairs.j[k] + 1]; });
    for (std::size_t p = 0; p < n; ++p) begin[p + 1] += begin[p];
    std::vector<std::uint32_t> fill(begin.begin(), begin.end() - 1);
    crossing([&](std::size_t k) { route[k] = fill[pairs.j[k]]++; });
    if (block < n) {  // (one block: no pair crosses)
      ASSERT_GT(begin[n], 0u) << "block " << block;
    }
    for (std::size_t p = 0; p <= n; ++p)
      ASSERT_EQ(pairs.slot_begin(p), begin[p]) << "block " << block << ", particle " << p;
    expect_reach_of_pairs(pairs, n, "a build");
    pairs.for_each_pair([&](std::size_t k) {
      ASSERT_EQ(pairs.route(k), route[k]) << "block " << block << ", pair " << k;
      if (route[k] != kLocal) {
        ASSERT_EQ(pairs.slot_owner(route[k]), pairs.j[k]);
      }
    });
  }
}

}  // namespace
}  // namespace dem
