"""``compare``'s Markdown: the protocol and its stopping rule, one table per
set, the best classical planner, the reference tours and what failed."""

from __future__ import annotations

REAL = "*"  # marks a ratio whose 95 % interval excludes 1
MAX_TOUR_ROWS = 20  # more maps x starts than this: the table gives their means


def _ratio(r: dict | None) -> str:
    if not r or r.get("geomean") is None:
        return "-"
    text = f"{r['geomean']:.2f}"
    if r["low"] is not None:
        text += f" [{r['low']:.2f}, {r['high']:.2f}]"
        text += f" {REAL}" if r["real"] else ""
    return text


def _share(x: float) -> str:
    """A share of runs in %: whole where it is whole, else to a tenth (199 of
    200 is 99.5, not the 100 that rounding half to even printed)."""
    pct = 100 * x
    return f"{pct:.0f}" if abs(pct - round(pct)) < 1e-9 else f"{pct:.1f}"


def _path(s: dict, name: str) -> str:
    missing = s[f"not_reached_{name}"]
    return f"{s[f'path_{name}_mean']:.1f}" + (f" ({missing} not)" if missing else "")


def _row(label: str, s: dict, ratio: str, tours: dict) -> str:
    ci = ""
    if s.get("completeness_low") is not None:
        ci = f" [{100 * s['completeness_low']:.1f}, {100 * s['completeness_high']:.1f}]"
    cells = [
        label,
        str(s["runs"]),
        f"{100 * s['completeness_mean']:.1f}{ci}",
        f"{_share(s['reached_95_share'])} / {_share(s['reached_99_share'])}",
        " / ".join(_path(s, n) for n in ("90", "95", "99")),
        " / ".join(f"{s[f'actions_{n}_mean']:.0f}" for n in ("90", "95", "99")),
        f"{s['auc_mean']:.3f}",
        str(s["crashes"]),
        f"{s['decision_ms_mean']:.2f}",
        ratio,
        _ratio(tours.get("oracle_tour")),
        _ratio(tours.get("lower_bound")),
    ]
    return "| " + " | ".join(cells) + " |"


HEADER = (
    "| policy | runs | final completeness % [95 % CI] | reached 95 / 99 % of runs | "
    "path to 90 / 95 / 99 % m | actions to 90 / 95 / 99 % | AUC | crashes | ms / decision | "
    "path to 95 % / {ref} [95 % CI] | / oracle tour | / lower bound |\n"
    "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"
)


def _set_section(name: str, s: dict, ref: str) -> list[str]:
    lines = [f"## {name}", "", f"{len(s['worlds'])} world(s).", ""]
    best = s["best_classical"]
    if best is not None:
        line = (
            f"Best classical planner: **{best['policy']}** (total path to 95 % "
            f"{best['path_95_total']:.1f} m)."
        )
        summary = s["summaries"].get(best["policy"], {})
        short, crashed = summary.get("not_reached_95", 0), summary.get("crashes", 0)
        if short:
            # A run that never reached 95 % counts at its full length, however
            # short a crash made it: say so where it makes the total small.
            line += (
                f" Its total counts {short} run(s) that never reached 95 % at their "
                f"full length; {crashed} of its runs ended by a crash."
            )
        lines += [line, ""]
    lines.append(HEADER.format(ref=ref))
    for label, summary in s["summaries"].items():
        if not summary["runs"]:
            lines.append(f"| {label} | 0 | no runs |" + " |" * 9)
            continue
        ratio = "1 (reference)" if label == ref else _ratio(s["ratios"].get(label))
        lines.append(_row(label, summary, ratio, s["tour_multiples"].get(label, {})))
    if best is not None and best["policy"] != ref:
        lines += ["", f"Path to 95 % / {best['policy']} (the best classical planner):", ""]
        for label, r in s["vs_best_classical"].items():
            lines.append(f"- {label}: {_ratio(r)}")
    reached = s.get("vs_best_classical_both_reached", {})
    if best is not None and any(
        r["pairs"] < s["vs_best_classical"][q]["pairs"] for q, r in reached.items()
    ):
        lines += [
            "",
            f"Path to 95 % / {best['policy']} over the pairs in which both runs reached 95 %:",
            "",
        ]
        for label, r in reached.items():
            lines.append(f"- {label}: {_ratio(r)} ({r['pairs']} pairs)")
    return lines + _tour_lines(s["reference_tours"]) + [""]


def _tour_lines(tours: dict) -> list[str]:
    """The reference tours per map and start (their means when there are many)."""
    if not tours:
        return []
    lines = ["", "| map # start | oracle tour m | lower bound m |", "| --- | --- | --- |"]
    shown = tours if len(tours) <= MAX_TOUR_ROWS else {}
    for where, t in shown.items():
        lines.append(
            f"| {where} | {t['oracle_tour']['length_m']:.1f} | {t['lower_bound']['length_m']:.1f} |"
        )
    if not shown:
        oracle = sum(t["oracle_tour"]["length_m"] for t in tours.values()) / len(tours)
        bound = sum(t["lower_bound"]["length_m"] for t in tours.values()) / len(tours)
        lines.append(
            f"| mean of {len(tours)} (each in compare.json) | {oracle:.1f} | {bound:.1f} |"
        )
    return lines


def markdown(report: dict) -> str:
    p = report["protocol"]
    ref = report["reference"]
    lines = [
        "# compare",
        "",
        f"Poses: {p['poses']}; {p['starts']} start(s) x {p['runs_per_start']} run(s) per world; "
        f"seed {p['seed']}.",
        "",
        f"Stopping rule (every policy): {p['stopping_rule']}",
        "",
        "Completeness is the true map's share of the world's footprint. A run that never "
        "reaches X % counts at its full length (the '(n not)' runs) and stays in the "
        "ratios. AUC: mean completeness over a path budget per world, start and run (the "
        "longest path of any policy there), a run's final value held after it ends. "
        f"Ratios are geometric means of paired per-run ratios with a 95 % bootstrap "
        f"interval; {REAL}: the interval excludes 1, a real difference; without {REAL} "
        "the difference is not shown to be real.",
        "",
    ]
    for name, s in report["sets"].items():
        lines += _set_section(name, s, ref)
    if report["failures"]:
        lines += ["## Failures", ""]
        for f in report["failures"]:
            what = f.get("job", "world")
            lines.append(f"- {f['world']} ({what}): {f['error']}")
        lines.append("")
    return "\n".join(lines)
