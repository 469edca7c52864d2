import json, sys
for p in sys.argv[1:]:
    d = json.load(open(p))
    runs = d.get("runs")
    n = sum(1 for _ in d["per_world"]) * d["starts"] * d["runs_per_start"]
    c = 100 * d["completeness_mean"]; cr = d["crashes"]
    print(f"{p}: {c:.1f} %, {cr} crashes of {n}, score {c - 50 * cr / n:.1f}, path {d['length_mean']:.1f} m")
