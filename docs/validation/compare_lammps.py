#!/usr/bin/env python3
"""Side-by-side table and force plot: this engine's impact against LAMMPS on the same bed.

usage: compare_lammps.py DEM_OUT LAMMPS_DIR SURFACE OUT_PNG
  DEM_OUT     output directory of `dem run cases/validation/lammps_impact.toml --bed ...`
  LAMMPS_DIR  the directory where ../shared/peers/impact/ ran (hist_H*.txt, fstep_H*.txt)
  SURFACE     the surface height both penetrations are measured from (m)
"""
import csv
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

R = 0.5


def load(fn):
    return [[float(v) for v in l.split()] for l in open(fn) if l.strip() and not l.startswith("#")]


def main():
    dem_out, lmp, surface, png = sys.argv[1], sys.argv[2], float(sys.argv[3]), sys.argv[4]
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    print("| H (m) | quantity | dem | LAMMPS | difference |")
    print("|---|---|---|---|---|")
    for H in (50, 10):
        rows = list(csv.DictReader(open(os.path.join(dem_out, "centre-H%d" % H, "impact_1.csv"))))
        t = [float(r["time_s"]) for r in rows]
        f = [float(r["force_z_kN"]) for r in rows]
        z = [float(r["rock_z_m"]) for r in rows]
        S = load(os.path.join(lmp, "fstep_H%d.txt" % H))  # step t Fz z (every step)
        hist = load(os.path.join(lmp, "hist_H%d.txt" % H))
        t0 = next(r[1] for r in S if r[2] > 1.0)
        lt = [r[1] - t0 for r in S]
        lf = [r[2] / 1e3 for r in S]
        ip = max(range(len(lf)), key=lambda i: lf[i])
        # this engine: the peak over every step is in impact_1.toml
        res = {}
        for line in open(os.path.join(dem_out, "centre-H%d" % H, "impact_1.toml")):
            k, _, v = line.partition(" = ")
            res[k.strip()] = v.strip()
        dp, dtp = float(res["peak_force_kN"]), float(res["peak_time_s"])
        print("| %d | peak force (kN) | %.1f | %.1f | %+.2f %% |" % (H, dp, lf[ip], 100 * (dp - lf[ip]) / lf[ip]))
        print("| %d | time of the peak (ms) | %.2f | %.2f | %+.2f %% |" % (H, 1e3 * dtp, 1e3 * lt[ip], 100 * (dtp - lt[ip]) / lt[ip]))
        for tq in (0.05, 0.1):
            r = min(range(len(t)), key=lambda i: abs(t[i] - tq))
            pd = surface - (z[r] - R)
            h = min(hist, key=lambda r: abs(r[1] - t0 - tq))
            pl = surface - (h[7] - R)
            print("| %d | penetration at %d ms (m) | %.4f | %.4f | %+.2f %% |" % (H, tq * 1e3, pd, pl, 100 * (pd - pl) / pl))
        ax.plot([1e3 * v for v in t], f, lw=1.3, label="dem, H = %d m" % H)
        ax.plot([1e3 * v for v in lt], lf, "--", lw=1.0, label="LAMMPS, H = %d m" % H)
    ax.set_xlim(0, 120)
    ax.set_xlabel("time since first contact (ms)")
    ax.set_ylabel("impact force on the rock (kN)")
    ax.set_title("Same bed, same contact constants: dem against LAMMPS (granular)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(png, dpi=120)


if __name__ == "__main__":
    main()
