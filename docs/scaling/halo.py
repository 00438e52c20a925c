#!/usr/bin/env python3
"""Halo (ghost-layer) fractions and message sizes of a domain decomposition of a sand bed.

The bed is cut into px x py columns over its full depth (the beds are shallow: 5 x 5 x 1.95 m);
each rank owns the grains whose centres lie in its column and keeps ghost copies of the grains
within the ghost width g = 2 r_max + skin of its faces (any grain that can touch one of its own
before the next list rebuild). The outer faces are rigid walls: no ghosts there. A pair across
a face is computed by both owners (no reverse force message); each keeps its own copy of the
pair's shear spring. Per step each rank sends its neighbours the state of the grains they ghost.

Usage: python3 docs/scaling/halo.py   (prints the tables of docs/SCALING.md)
"""
import math

R_MAX = 0.06          # m, largest sand radius (cases/beds/large.toml)
SKIN = 0.02           # m, Verlet skin (engine default)
GHOST = 2 * R_MAX + SKIN
DEPTH = 1.9467        # m, the prepared large bed's surface
N_LARGE = 76801
DENSITY = N_LARGE / (5.0 * 5.0 * DEPTH)  # grains per m^3
# Per ghost and step: position, velocity, angular velocity (9 doubles), radius (1 double),
# id (8 B) and material (2 B, padded to 8): 96 bytes.
GHOST_BYTES = 96
# Per grain migrating at a rebuild: its state (16 doubles) and its shear springs (~6 contacts x
# (partner id 8 B + spring 3 doubles)).
MIGRATE_BYTES = 16 * 8 + 6 * (8 + 24)
NS_PER_PARTICLE_STEP = 30.0  # measured, 76,801 bed, 1 core (docs/PERFORMANCE.md), for scale
BANDWIDTH = 10e9             # B/s, a modest cluster interconnect (100 Gb/s class ~12 GB/s)
LATENCY = 2e-6               # s per message


def grid(p):
    """The most nearly square px x py = p."""
    best = (p, 1)
    for px in range(1, p + 1):
        if p % px == 0:
            py = p // px
            if abs(px - py) < abs(best[0] - best[1]):
                best = (px, py)
    return best


def decompose(lx, ly, p):
    px, py = grid(p)
    a, b = lx / px, ly / py
    owned = a * b  # column cross-section, m^2
    ghosts, neighbours = [], []
    for i in range(px):
        for j in range(py):
            # ghost region: the column grown by GHOST on each inner face, minus the column
            ex = a + GHOST * ((i > 0) + (i < px - 1))
            ey = b + GHOST * ((j > 0) + (j < py - 1))
            ghosts.append(ex * ey - owned)
            nb = 0
            for di in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    if (di or dj) and 0 <= i + di < px and 0 <= j + dj < py:
                        nb += 1
            neighbours.append(nb)
    mean_ghost = sum(ghosts) / len(ghosts)
    worst_ghost = max(ghosts)
    grains_owned = owned * DEPTH * DENSITY
    g_worst = worst_ghost * DEPTH * DENSITY
    return dict(px=px, py=py, a=a, b=b, owned=grains_owned,
                halo_mean=mean_ghost / owned, halo_worst=worst_ghost / owned,
                ghost_bytes=g_worst * GHOST_BYTES, neighbours=max(neighbours),
                compute_s=grains_owned * NS_PER_PARTICLE_STEP * 1e-9,
                comm_s=g_worst * GHOST_BYTES / BANDWIDTH + max(neighbours) * LATENCY)


def table(name, lx, ly, ranks):
    n = lx * ly * DEPTH * DENSITY
    print(f"\n{name}: {n:,.0f} grains, {lx:.1f} x {ly:.1f} x {DEPTH:.2f} m, ghost width "
          f"{GHOST:.2f} m\n")
    print("| ranks | grid | column (m) | grains a rank | halo, mean | halo, worst | ghost state a "
          "step, worst rank | neighbours | compute a step (1 core) | exchange a step |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for p in ranks:
        d = decompose(lx, ly, p)
        print(f"| {p} | {d['px']} x {d['py']} | {d['a']:.3f} x {d['b']:.3f} | {d['owned']:,.0f} | "
              f"{100 * d['halo_mean']:.0f} % | {100 * d['halo_worst']:.0f} % | "
              f"{d['ghost_bytes'] / 1e3:,.0f} kB | {d['neighbours']} | "
              f"{1e3 * d['compute_s']:.2f} ms | {1e6 * d['comm_s']:.0f} us |")


if __name__ == "__main__":
    ranks = [8, 16, 32, 64, 128, 256, 512]
    table("The paper's bed", 5.0, 5.0, ranks)
    side = math.sqrt(10e6 / (DEPTH * DENSITY))
    table("A 10 M-grain bed (the same depth and packing, square)", side, side, ranks)
    print(f"\nPer grain migrating at a rebuild: {MIGRATE_BYTES} B (state and shear springs).")
