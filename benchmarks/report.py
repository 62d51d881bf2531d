"""The docs' measurement tables, generated from ``benchmarks/results/*.json``.

    python benchmarks/report.py            # rewrite the generated blocks of docs/performance.md, docs/studies.md
    python benchmarks/report.py --check    # exit 1 if a block is not what the results files give

A generated block sits between ``<!-- benchmarks: NAME -->`` and
``<!-- /benchmarks: NAME -->``; everything outside the markers is prose and
left alone.  Each table is made from the newest results file that measured
it and says which file, machine, load, commit and command; the verdicts are
judged from the file's numbers by the rules of ``harness.GOALS`` (the file's
own ``verdicts`` are what its run printed).  A results file
that is not one stops the report with one line naming the file and the key
(exit 2).
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import harness  # noqa: E402

DOCS = (harness.ROOT / "docs" / "performance.md", harness.ROOT / "docs" / "studies.md")
BLOCK = re.compile(r"(<!-- benchmarks: (?P<name>[a-z_]+) -->\n)(?P<body>.*?)(<!-- /benchmarks: (?P=name) -->)", re.S)


def load_all(directory: Path) -> list[tuple[str, dict[str, Any]]]:
    """Every results file of ``directory`` as ``(file name, content)``, oldest first (by date, then name)."""
    found = [(p.name, harness.read_results(p)) for p in sorted(Path(directory).glob("*.json"))]
    return sorted(found, key=lambda item: (item[1]["date"], item[0]))


def newest(results: list[tuple[str, dict[str, Any]]], goal: str) -> tuple[str, dict[str, Any]] | None:
    having = [r for r in results if r[1]["measurements"].get(goal)]
    return having[-1] if having else None


def source(name: str, data: dict[str, Any]) -> str:
    """Where a table's numbers come from: the file, machine, load, commit, size and command."""
    m, load, c = data["machine"], data["load"], data["commit"]
    dirty = " (with uncommitted changes)" if c.get("dirty") else ""
    return (
        f"From `benchmarks/results/{name}`: {data['date'][:10]}, {m['cpu']}, {m['cores']} cores, load "
        f"{' '.join(f'{x:.2f}' for x in load['before'])} before and {' '.join(f'{x:.2f}' for x in load['after'])} "
        f"after; commit {str(c.get('id', ''))[:10] or 'unknown'}{dirty}; {data['size']} size; `{data['command']}`."
    )


def table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in rows])


def ms(x: float) -> str:
    return f"{1e3 * x:.3g} ms" if x < 1.0 else f"{x:.3g} s"


def us(x: float) -> str:
    return f"{1e6 * x:.1f} us"


def pct(x: float | None) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.2f} %"


# -- the blocks ------------------------------------------------------------------------------------


def verdicts(results: list[tuple[str, dict[str, Any]]]) -> str:
    """The newest verdict of each goal, judged from the file's numbers by the current rules of harness.GOALS."""
    rows = []
    for goal, (claim, _) in harness.GOALS.items():
        judged = [(n, d, harness.verdicts(d["measurements"]).get(goal)) for n, d in results]
        found = [(n, d, v) for n, d, v in judged if v is not None]
        if not found:
            continue
        name, data, v = found[-1]
        met = {True: "met", False: "not met", None: "-"}[v.met]
        load = f"{data['load']['before'][0]:.1f} / {data['load']['after'][0]:.1f}"
        rows.append([claim, met, v.line.replace("|", "/"), f"`{name}`", load, data["size"]])
    return table(["goal", "verdict", "measured", "results file", "load (1 min) before / after", "size"], rows)


def files(results: list[tuple[str, dict[str, Any]]]) -> str:
    rows = [
        [
            f"`{n}`",
            d["date"][:16],
            f"{d['machine']['cpu']} ({d['machine']['cores']} cores)",
            str(d["commit"].get("id", ""))[:10],
            d["size"],
            ", ".join(d["measurements"]),
        ]
        for n, d in results
    ]
    return table(["file", "date (UTC)", "machine", "commit", "size", "measured"], rows)


def kernel(name: str, data: dict[str, Any]) -> str:
    records = data["measurements"]["kernel"]
    cells = sorted({int(k.split()[0].split("=")[1]) for k in records})
    columns = [(k, c) for k in ("compiled",) for c in ("rate", "rate_and_jacobian")]
    rows = []
    for n in cells:
        row = [str(n)]
        for kernel_name, call in columns:
            r = records.get(f"N={n} {kernel_name} {call}")
            row.append(us(r["min"]) if r else "-")
        rows.append(row)
    header = ["N"] + [f"{k} {c.replace('_', ' ')}" for k, c in columns]
    return table(header, rows) + "\n\nBest of pytest-benchmark's calibrated rounds, wall clock, one evaluation."


def kernel_share(name: str, data: dict[str, Any]) -> str:
    rows = []
    for key, r in data["measurements"]["kernel_share"].items():
        rows.append(
            [
                key,
                ms(r["wall"]),
                ms(r.get("compiled kernel", math.nan)),
                ms(r.get("factor and solve", math.nan)),
                f"{r['wall'] / r['kernel_wall']:.2f}",
                ms(r.get("rate and Jacobian methods", math.nan)),
            ]
        )
    header = [
        "scene",
        "integration (in memory)",
        "in the compiled kernel",
        "in factorizations and solves",
        "integration / both",
        "in the model's rate and Jacobian methods",
    ]
    return table(header, rows)


def peers(name: str, data: dict[str, Any]) -> str:
    records = data["measurements"]["peers"]
    rows = []
    for key, r in records.items():
        scene, _, method = key.partition(" ")
        if "wall" not in r:
            rows.append([scene, method, "no rung within 0.3 %", "-", "-", "-", "-"])
            continue
        ours = records.get(f"{scene} default")
        ratio = f"{r['wall'] / ours['wall']:.2f}" if ours and "wall" in ours else "-"
        rtol = "default" if r["rtol"] is None else f"{r['rtol']:g}"
        rows.append([scene, method, rtol, pct(r["error"]), ms(r["wall"]), ms(r["cpu"]), ratio])
    header = ["scene", "method", "cheapest rtol within 0.3 %", "W error", "wall", "CPU", "wall / default"]
    return table(header, rows) + "\n\nIntegration only, in one process; the least of the rounds."


def output(name: str, data: dict[str, Any]) -> str:
    rows = [
        [key, ms(r["memory_wall"]), ms(r["directory_wall"]), ms(r["per_frame"])]
        for key, r in data["measurements"]["output"].items()
    ]
    return table(["scene", "run in memory", "run into a directory", "files per frame"], rows)


def scaling(name: str, data: dict[str, Any]) -> str:
    records = data["measurements"]["scaling"]
    rows = [[key.split("=")[1], str(r["steps"]), ms(r["per_step"])] for key, r in records.items()]
    cells = [int(k.split("=")[1]) for k in records]
    per = [r["per_step"] for r in records.values()]
    big = [(n, p) for n, p in zip(cells, per) if n >= 800]
    note = ""
    if len(big) >= 2:
        xs = [math.log(n) for n, _ in big]
        ys = [math.log(p) for _, p in big]
        mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
        slope = sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sum((x - mx) ** 2 for x in xs)
        note = f"\n\nSlope of log(time per step) against log N over N >= 800: {slope:.2f} (O(N): 1 or less)."
    return table(["N", "accepted steps", "wall per accepted step"], rows) + note


def theory_table(name: str, data: dict[str, Any]) -> str:
    records = data["measurements"]["theory_table"]
    root, tab = records.get("root search"), records.get("table")
    rows = []
    if root:
        rows.append(["root search (`shearband.steady_state`)", us(root["per_rate"]), "-"])
    if tab:
        rows.append(["per-run table, lookup", us(tab["per_rate"]), ms(tab["build"]) + " (first lookups)"])
    note = f"\n\nRoot search / table: {root['per_rate'] / tab['per_rate']:.0f}x." if root and tab else ""
    return table(["method", "per rate", "build"], rows) + note


def controller(name: str, data: dict[str, Any]) -> str:
    records = data["measurements"]["controller"]
    rows = []
    for key, cap in records.items():
        if not key.endswith(" cap") or key.endswith("no cap"):
            continue
        free = records.get(key[: -len(" cap")] + " no cap")
        if not free:
            continue

        def counts(r: dict[str, Any]) -> str:
            attempts = r["steps"] + r["rejected"]
            return f"{r['steps']} steps, {r['rejected']} rejected ({100 * r['rejected'] / attempts:.1f} %)"

        rows.append([key[: -len(" cap")], counts(free), counts(cap), f"{cap['wall'] / free['wall']:.2f}"])
    return table(["scene, rodas4p", "no cap", "cap (as shipped)", "wall, cap / no cap"], rows)


def fixed_cost(name: str, data: dict[str, Any]) -> str:
    records = data["measurements"]["fixed_cost"]
    rows = []
    for key, r in records.items():
        fixed = r.get("fixed_wall")
        rows.append([key, ms(r["wall"]), ms(fixed) if fixed is not None else "-"])
    first = data["measurements"].get("first_run", {}).get("run")
    text = table(["process", "whole (wall)", "whole minus the run loop"], rows)
    if first:
        text += (
            f"\n\nFirst run (`{first['command']}`, whole process): {ms(first['cold_wall'])} with an empty kernel "
            f"cache, {ms(first['warm_wall'])} with a warm one."
        )
    return text


def rheometer(name: str, data: dict[str, Any]) -> str:
    records = data["measurements"]["rheometer"]
    rows = [[key, str(r["points"]), ms(r["wall"]), pct(r.get("worst_error"))] for key, r in records.items()]
    sets = (records.get("shearband sweep") or {}).get("sets") or []
    run = " ".join(f"`--set {s}`" for s in sets) if sets else "as shipped"
    return (
        table(["side (2 processes)", "points", "wall, whole", "worst W or dilation error"], rows)
        + f"\n\nPoints: {run}."
    )


def baseline(name: str, data: dict[str, Any]) -> str:
    rows = [
        [key, ms(r["old_wall"]), ms(r["new_wall"]), f"{r['new_wall'] / r['old_wall']:.2f}"]
        for key, r in data["measurements"]["baseline"].items()
    ]
    return table(["scene, numerics", "baseline tree", "this tree", "this / baseline"], rows)


def studies(name: str, data: dict[str, Any]) -> str:
    rows = []
    for key, r in data["measurements"]["studies"].items():
        sets = " ".join(f"`--set {s}`" for s in r.get("sets", [])) or "as shipped"
        rows.append(
            [
                f"`{key}.toml`",
                sets,
                str(r["points"]),
                f"{r['point_wall_min']:.2g}-{r['point_wall_max']:.2g} s",
                ms(r["wall"]),
            ]
        )
    header = [
        "sweep",
        "run",
        "points",
        "a point's own run (its worker)",
        "whole `shearband sweep --workers 2` process",
    ]
    return table(header, rows)


#: block name -> (goal whose newest file it shows, renderer); None: built from every file
TABLES: dict[str, tuple[str | None, Callable[..., str]]] = {
    "verdicts": (None, verdicts),
    "files": (None, files),
    "fixed_cost": ("fixed_cost", fixed_cost),
    "peers": ("peers", peers),
    "kernel": ("kernel", kernel),
    "kernel_share": ("kernel_share", kernel_share),
    "rheometer": ("rheometer", rheometer),
    "baseline": ("baseline", baseline),
    "output": ("output", output),
    "scaling": ("scaling", scaling),
    "theory_table": ("theory_table", theory_table),
    "controller": ("controller", controller),
    "studies": ("studies", studies),
}


def render(block: str, results: list[tuple[str, dict[str, Any]]]) -> str:
    if block not in TABLES:
        raise KeyError(f"unknown generated block {block!r} (known: {', '.join(TABLES)})")
    goal, make = TABLES[block]
    if goal is None:
        return make(results) + "\n" if results else "No results file yet.\n"
    found = newest(results, goal)
    if found is None:
        return "Not measured yet: no results file has these numbers.\n"
    name, data = found
    return f"{make(name, data)}\n\n{source(name, data)}\n"


def generate(text: str, results: list[tuple[str, dict[str, Any]]]) -> str:
    """``text`` with every generated block rewritten from ``results``."""
    return BLOCK.sub(lambda m: m.group(1) + render(m.group("name"), results) + m.group(4), text)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, default=harness.RESULTS, help="directory of the results files")
    parser.add_argument("--check", action="store_true", help="only check that the docs are up to date")
    parser.add_argument("docs", type=Path, nargs="*", default=list(DOCS))
    args = parser.parse_args(argv)
    try:
        results = load_all(args.results)
        stale = []
        for path in args.docs:
            text = path.read_text()
            new = generate(text, results)
            if new != text:
                stale.append(path)
                if not args.check:
                    path.write_text(new)
    except (harness.MalformedResult, KeyError) as exc:
        print(f"report: {exc}", file=sys.stderr)
        return 2
    if args.check and stale:
        print(
            f"report: not up to date with {args.results}: {', '.join(map(str, stale))} "
            "(run python benchmarks/report.py)",
            file=sys.stderr,
        )
        return 1
    for path in [] if args.check else stale:
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
