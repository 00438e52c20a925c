#!/usr/bin/env python3
"""Figures of a `dem run` or `dem study` output directory (matplotlib).

usage: plot_results.py DIR run     figures of DIR/summary.json (one run)
       plot_results.py DIR study   figures of DIR/study.json (the whole study)
"""
import csv
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read_csv(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return {k: [float(r[k]) for r in rows] for k in (rows[0].keys() if rows else [])}


def save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    print("wrote", path)


def series_figures(root, summary, figdir):
    made = []
    for s in summary["series"]:
        label = s["name"] + (" (" + s["variant"] + ")" if s.get("variant") else "")
        title = "%s, H = %g m" % (label, s["height_m"])
        for column, ylabel, stem in (("force_z_kN", "impact force (kN)", "force"),
                                     ("penetration_m", "penetration depth (m)", "penetration")):
            fig, ax = plt.subplots(figsize=(7, 4.2))
            for imp in s["impacts"]:
                path = os.path.join(root, s["dir"], "impact_%d.csv" % imp["index"])
                if not os.path.exists(path):
                    continue
                d = read_csv(path)
                if d:
                    ax.plot([t * 1e3 for t in d["time_s"]], d[column],
                            label="impact %d" % imp["index"], lw=1.2)
            ax.set_xlabel("time since first contact (ms)")
            ax.set_ylabel(ylabel)
            ax.set_title(stem.capitalize() + " history: " + title)
            ax.grid(alpha=0.3)
            ax.legend()
            name = os.path.join(figdir, "%s_%s.png" % (stem, s["dir"].replace("/", "_")))
            save(fig, name)
            made.append(name)
        cut = os.path.join(root, s["dir"], "impact_%d_cut.csv" % s["impacts"][-1]["index"])
        if os.path.exists(cut):
            d = read_csv(cut)
            sand = [k for k, t in enumerate(d["type"]) if t == 1]
            fig, ax = plt.subplots(figsize=(8, 3.6))
            sc = ax.scatter([d["x_m"][k] for k in sand], [d["z_m"][k] for k in sand],
                            c=[d["displacement_z_m"][k] for k in sand], s=4, cmap="viridis")
            fig.colorbar(sc, ax=ax, label="vertical displacement (m)")
            ax.set_aspect("equal")
            ax.set_xlabel("x (m)")
            ax.set_ylabel("z (m)")
            ax.set_title("Cut through the impact point after impact %d: %s"
                         % (s["impacts"][-1]["index"], title))
            name = os.path.join(figdir, "cut_%s.png" % s["dir"].replace("/", "_"))
            save(fig, name)
            made.append(name)
    # peaks against impact number, one line per series and height
    for key, ylabel, stem in (("peak_force_kN", "peak impact force (kN)", "peak_force"),
                              ("max_penetration_m", "maximum penetration (m)", "peak_penetration")):
        fig, ax = plt.subplots(figsize=(6.5, 4.2))
        for s in summary["series"]:
            if len(s["impacts"]) < 2:
                continue
            ax.plot([i["index"] for i in s["impacts"]], [i[key] for i in s["impacts"]], "o-",
                    label="%s H = %g m%s" % (s["name"], s["height_m"],
                                             " " + s["variant"] if s.get("variant") else ""))
        if ax.lines:
            ax.set_xlabel("impact number")
            ax.set_ylabel(ylabel)
            ax.set_title(ylabel.capitalize() + " against impact number")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
            name = os.path.join(figdir, stem + "_vs_impact.png")
            save(fig, name)
            made.append(name)
        else:
            plt.close(fig)
    return made


def study_figures(root, study, figdir):
    lab = study.get("labiouse")
    if lab:
        fig, ax = plt.subplots(figsize=(6.5, 4.2))
        for t, rows in sorted(lab["simulated"].items(), key=lambda kv: int(kv[0])):
            ax.plot([r[0] for r in rows], [r[1] for r in rows], "o-", label="simulation, impact %s" % t)
        hs = [r[0] for r in lab["formula"]]
        ax.plot(hs, [r[1] for r in lab["formula"]], "k--", label="Labiouse, M_E = %g kN/m2" % lab["me"])
        if lab.get("formula_measured"):
            ax.plot(hs, [r[1] for r in lab["formula_measured"]], "k:",
                    label="Labiouse, measured M_E = %.0f kN/m2" % lab["me_measured"])
        ax.set_xlabel("drop height H (m)")
        ax.set_ylabel("peak impact force (kN)")
        ax.set_title("Peak force: simulation against the Labiouse formula")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        save(fig, os.path.join(figdir, "labiouse.png"))
    fit = study.get("alpha_fit")
    if fit and fit.get("a") is not None:
        fig, ax = plt.subplots(figsize=(6.5, 4.2))
        for h, rows in sorted(fit["ratios"].items(), key=lambda kv: float(kv[0])):
            ax.plot([r[0] for r in rows], [r[1] for r in rows], "o", label="H = %s m" % h)
        ts = [1 + 0.05 * k for k in range(int((fit["t_max"] - 1) / 0.05) + 1)]
        ax.plot(ts, [fit["a"] - fit["b"] * fit["c"] ** t for t in ts], "k-",
                label="alpha(t) = %.3f - %.3f * %.3f^t" % (fit["a"], fit["b"], fit["c"]))
        ax.set_xlabel("impact number t")
        ax.set_ylabel("P_t / P_1")
        ax.set_title("Multi-impact coefficient alpha(t)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        save(fig, os.path.join(figdir, "alpha_fit.png"))
    pos = study.get("positions")
    if pos:
        for key, ylabel, stem in (("force", "peak impact force (kN)", "positions_force"),
                                  ("penetration", "maximum penetration (m)", "positions_penetration")):
            fig, ax = plt.subplots(figsize=(6.5, 4.2))
            for h, rows in sorted(pos["by_height"].items(), key=lambda kv: float(kv[0])):
                ax.plot([r["offset_m"] for r in rows], [r[key + "_single"] for r in rows], "o-",
                        label="single, H = %s m" % h)
                ax.plot([r["offset_m"] for r in rows], [r[key + "_after"] for r in rows], "s--",
                        label="after a centre impact, H = %s m" % h)
            ax.set_xlabel("offset of the impact point from O (m)")
            ax.set_ylabel(ylabel)
            ax.set_title("Impact position: single impact against after a centre impact")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
            save(fig, os.path.join(figdir, stem + ".png"))


def main():
    root, mode = sys.argv[1], sys.argv[2]
    figdir = os.path.join(root, "figures")
    os.makedirs(figdir, exist_ok=True)
    if mode == "run":
        with open(os.path.join(root, "summary.json")) as f:
            series_figures(root, json.load(f), figdir)
    else:
        with open(os.path.join(root, "study.json")) as f:
            study = json.load(f)
        for case_dir in study.get("case_dirs", []):
            sub = os.path.join(root, case_dir)
            with open(os.path.join(sub, "summary.json")) as f:
                os.makedirs(os.path.join(sub, "figures"), exist_ok=True)
                series_figures(sub, json.load(f), os.path.join(sub, "figures"))
        study_figures(root, study, figdir)


if __name__ == "__main__":
    main()
