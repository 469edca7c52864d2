"""Validation sums over 3 seeds per snapshot band: run 17 vs runs 11 and 16 (the seeds and snapshots each run has)."""
import json
def load(run):
    per = {}
    for s in range(3):
        for snap in json.load(open(f"{run}/s{s}/validation.json"))["snapshots"]:
            per.setdefault(int(snap["updates"]), {})[s] = snap
    return per
runs = {"run17": load("results/general/run17"), "run11": load("results/general/run11"), "run16": load("results/general/run16")}
def band(per, lo, hi):
    snaps = [v for u, d in per.items() if lo <= u <= hi for v in d.values()]
    n = sum(s["runs"] for s in snaps)
    return (100 * sum(s["completeness_mean"] * s["runs"] for s in snaps) / n, sum(s["crashes"] for s in snaps), sum(s.get("at_limit", 0) for s in snaps), n)
for lo, hi in [(10000, 50000), (60000, 100000), (100000, 100000)]:
    print(f"{lo//1000}-{hi//1000}k: " + " | ".join(f"{k} {c:.1f}% {cr} crashes {al} at limit /{n}" for k, (c, cr, al, n) in ((k, band(v, lo, hi)) for k, v in runs.items())))
print("per snapshot (sum of 3 seeds): updates  run17 compl/crashes/limit  run11")
for u in sorted(runs["run17"]):
    a = runs["run17"][u]; b = runs["run11"].get(u, {})
    f = lambda d: f"{100*sum(x['completeness_mean'] for x in d.values())/max(1,len(d)):5.1f} {sum(x['crashes'] for x in d.values()):3} {sum(x.get('at_limit',0) for x in d.values()):3}"
    print(f"{u:7} {f(a)} | {f(b)}")
