// A probe of the pair kernels' speed per pair outside the engine, for comparing how the kernel
// objects were compiled (docs/PERFORMANCE.md, "The pair kernels' build": the sanitizers' cost).
// 4,000 random spheres in a 1.2 m cube (radii 0.03-0.06 m), every pair within 0.01 m of touching
// (18,320 pairs), the paper's law (deformability rule) on a uniform table, 200 calls over all.
// Built by CMake with the tree's flags: build/bench/kernel_probe (release). The figures of
// docs/performance/HISTORY.md ("The pair kernels' build") were taken by hand against each build's
// kernel objects:
//   release:  c++ -I. -O3 -DNDEBUG -ffp-contract=off -march=native -std=c++20
//               bench/kernel_probe.cpp build/kernels/libdem_kernels.a -o /tmp/probe && /tmp/probe
//   ASan + UBSan, the kernels as the asan preset builds them (K: its two pair-kernel objects,
//   build-asan/kernels/CMakeFiles/dem_kernels.dir/pair_kernels{,_other_laws}.cpp.o):
//             c++ -I. -O2 -g -DNDEBUG -fsanitize=address,undefined -fno-sanitize=vptr
//               -fno-omit-frame-pointer -ffp-contract=off -march=native -std=c++20
//               bench/kernel_probe.cpp $K -o /tmp/probe_asan && /tmp/probe_asan
// (or `cmake --preset asan -DDEM_BUILD_BENCH=ON` then `cmake --build build-asan --target
// kernel_probe`). Per-pair figures move with the machine's phase: compare builds in one run.
#include <chrono>
#include <cstdio>
#include <random>
#include <vector>

#include "kernels/kinematics.hpp"
#include "kernels/pair_kernels.hpp"
using namespace dem;
namespace {
constexpr std::size_t n = 4000;
}  // namespace
int main() {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(-1, 1), ur(0.03, 0.06);
  std::vector<double> x(n), y(n), z(n), vx(n), vy(n), vz(n), wx(n), wy(n), wz(n), r(n), im(n);
  std::vector<std::uint16_t> mat(n, 0);
  for (std::size_t k = 0; k < n; ++k) {
    x[k] = 0.6 * u(rng), y[k] = 0.6 * u(rng), z[k] = 0.6 * u(rng);
    vx[k] = u(rng);
    vy[k] = u(rng);
    vz[k] = u(rng);
    wx[k] = u(rng);
    wy[k] = u(rng);
    wz[k] = u(rng);
    r[k] = ur(rng);
    im[k] = 1.0 / (2600 * 4.18879 * r[k] * r[k] * r[k]);
  }
  std::vector<std::uint32_t> pi, pj;
  for (std::uint32_t a = 0; a < n; ++a)
    for (std::uint32_t b = a + 1; b < n; ++b) {
      const double dx = x[b] - x[a], dy = y[b] - y[a], dz = z[b] - z[a], reach = r[a] + r[b] + 0.01;
      if (dx * dx + dy * dy + dz * dz < reach * reach) pi.push_back(a), pj.push_back(b);
    }
  const std::size_t np = pi.size();
  alignas(64) static double pk[kPackedStride * n];
  for (std::size_t k = 0; k < n; ++k) {
    const double v[kPackedStride] = {x[k],  y[k],  z[k],  r[k],  vx[k], vy[k],
                                     vz[k], im[k], wx[k], wy[k], wz[k], 0};
    for (std::size_t c = 0; c < kPackedStride; ++c) pk[kPackedStride * k + c] = v[c];
  }
  std::vector<double> sx(np, 0), sy(np, 0), sz(np, 0), out(8, 0);
  alignas(64) static double sums_s[kOutStride * n] = {};
  double* sums = sums_s;
  std::vector<std::uint32_t> route(np, kLocal);
  SphereArrays s{x.data(),  y.data(),  z.data(),  vx.data(), vy.data(), vz.data(),
                 wx.data(), wy.data(), wz.data(), r.data(),  im.data(), mat.data()};
  s.packed = pk;
  PairArrays p{np,        pi.data(), pj.data(),  sx.data(),   sy.data(),
               sz.data(), sums,      out.data(), route.data()};
  const PairParams paper = PairParams::deformability(30e6, 10, 0.5, 0.0, 0.0);
  ParamTable t{1, &paper, true};
  for (KernelKind kind : {KernelKind::packed, KernelKind::simd}) {
    const auto t0 = std::chrono::steady_clock::now();
    for (int it = 0; it < 200; ++it) pair_forces(kind, s, p, t, 2e-5, 0, np);
    const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf("%s: %zu pairs, %.1f ns/pair\n", to_string(kind), np,
                sec / 200 / static_cast<double>(np) * 1e9);
  }
}
