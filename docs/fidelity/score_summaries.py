#!/usr/bin/env python3
"""The objective of a calibration file (cases/lib/calibrate.cpp calibration_objective: the
weighted RMS of the targets' relative errors) for impacts already run, from their summaries.

usage: score_summaries.py CALIBRATION.toml SUMMARY.json [SUMMARY.json ...]
  The summaries together must hold every height the targets name (their first series).
"""
import json
import math
import sys
import tomllib


def main():
    cal = tomllib.load(open(sys.argv[1], "rb"))
    impacts = {}
    for f in sys.argv[2:]:
        for ser in json.load(open(f))["series"]:
            impacts.setdefault(int(ser["height_m"]), ser["impacts"])
    total = weights = 0.0
    for t in cal["target"]:
        imp = impacts[t["height"]]
        value = imp[t.get("impact", 1) - 1][t["observable"]]
        if "relative_to" in t:
            value /= imp[t["relative_to"] - 1][t["observable"]]
        error = (value - t["value"]) / abs(t["value"])
        total += t.get("weight", 1.0) * error * error
        weights += t.get("weight", 1.0)
    print("%.4f" % math.sqrt(total / weights))


if __name__ == "__main__":
    main()
