"""Training episodes per 20k env steps, run 17 against run 11: crash, stop and limit shares, completeness."""
import csv, sys
from collections import defaultdict
def stats(path, stop):
    b = defaultdict(lambda: [0, 0, 0, 0, 0.0])
    steps = 0
    for r in csv.DictReader(open(path)):
        steps += int(r["actions"])
        k = steps // 20000
        t = b[k]; t[0] += 1; t[1] += r["crashed"] == "True"
        t[4] += float(r["completeness"])
        if r["crashed"] != "True" and float(r["completeness"]) < 0.99 and int(r["actions"]) < 500:
            t[2] += 1
        if int(r["actions"]) >= 500: t[3] += 1
    return b
for s in range(3):
    a = stats(f"results/general/run17/s{s}/episodes.csv", True)
    c = stats(f"results/general/run11/s{s}/episodes.csv", True)
    print(f"seed {s}: steps | run17 eps crash% stop% limit% compl | run11 eps crash% stop% limit% compl")
    for k in sorted(a):
        x, y = a[k], c.get(k, [1, 0, 0, 0, 0])
        print(f"  {20*k:>3}k | {x[0]:4} {100*x[1]/x[0]:5.1f} {100*x[2]/x[0]:5.1f} {100*x[3]/x[0]:5.1f} {100*x[4]/x[0]:5.1f} | {y[0]:4} {100*y[1]/y[0]:5.1f} {100*y[2]/y[0]:5.1f} {100*y[3]/y[0]:5.1f} {100*y[4]/y[0]:5.1f}")
