#!/usr/bin/env python3
"""Side-by-side table of sampler benchmark results (feedopt's and Optuna's).

    python3 benches/samplers_merge.py target/samplers-feedopt.json target/samplers-optuna.json

Each FILE is {"tool": str, "runs": [{"problem", "sampler", "seed", "wall_s",
"suggest_s"?, "trials": [{"values": [...]|null, "violation": v}]}], "problems"?:
{name: {"directions": ["min"|"max", ...], "hv_reference": [...], "optimum": x}}}.

Per problem, one row per sampler, over its seeds:
  * one objective: median [q1, q3] of the best feasible value after each budget
    (20, 40, 80, 160 trials), in the objective's own direction ("-" where the
    quantile falls on a run with no feasible trial yet);
  * several objectives: the hypervolume of the feasible non-dominated set, in
    minimisation space (max objectives negated, reference likewise), against
    the problem's reference point (zdt1/zdt2 [1.1, 1.1], te-cost [25, 170], or
    "hv_reference" from a file); "-" where a run has no feasible trial yet;
  * gap of the median to the known optimum at the largest budget (branin
    0.397887, hartmann6 -3.32237, gramacy 0.5998, zdt1 HV 0.876667, zdt2 HV
    0.543333, or "optimum" from a file for one objective);
  * mean time per trial spent in the sampler (runs with suggest_s) and median wall time per run.
Then one verdict line per problem: is feedopt's `auto` median at least as good
as Optuna's default sampler at every budget from 40 on?

Only the standard library is used, so any Python 3.8+ runs it.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
from collections import OrderedDict

BUDGETS = [20, 40, 80, 160]
VERDICT_FROM = 40

DEFAULT_REFERENCE = {
    "zdt1": [1.1, 1.1],
    "zdt2": [1.1, 1.1],
    "te-cost": [25.0, 170.0],
}
DEFAULT_OPTIMUM = {  # single objective: best value; several: HV at DEFAULT_REFERENCE
    "branin": 0.397887,
    "hartmann6": -3.32237,
    "gramacy": 0.5998,
    "zdt1": 0.876667,
    "zdt2": 0.543333,
}


# ------------------------------------------------------------------ numbers


def quantile(sorted_xs: list[float], q: float) -> float:
    """Linear interpolation between order statistics (numpy's default)."""
    n = len(sorted_xs)
    if n == 0:
        return math.nan
    pos = (n - 1) * q
    lo = math.floor(pos)
    hi = min(lo + 1, n - 1)
    a, b = sorted_xs[lo], sorted_xs[hi]
    frac = pos - lo
    if frac == 0 or a == b:
        return a
    if math.isinf(a) or math.isinf(b):
        return a if math.isinf(a) else b
    return a + (b - a) * frac


def fmt(x: float | None, width: int = 0) -> str:
    if x is None or not math.isfinite(x):
        s = "-"
    else:
        ax = abs(x)
        if ax != 0 and (ax >= 1e5 or ax < 1e-3):
            s = f"{x:.3e}"
        else:
            s = f"{x:.5g}" if ax < 1e4 else f"{x:.0f}"
    return s.rjust(width) if width else s


def dominates(a: tuple, b: tuple) -> bool:
    return all(x <= y for x, y in zip(a, b)) and any(x < y for x, y in zip(a, b))


def nondominated(points: list[tuple]) -> list[tuple]:
    pts = sorted(set(points))
    out = []
    for p in pts:
        if not any(dominates(q, p) for q in out):
            out = [q for q in out if not dominates(p, q)]
            out.append(p)
    return out


def hypervolume(points: list[tuple], ref: list[float]) -> float:
    """Hypervolume (minimisation) of `points` against `ref`; exact, by slicing."""
    pts = [p for p in points if all(x < r for x, r in zip(p, ref))]
    if not pts:
        return 0.0
    pts = nondominated(pts)
    m = len(ref)
    if m == 1:
        return ref[0] - min(p[0] for p in pts)
    if m == 2:
        pts.sort()
        hv, prev_y = 0.0, ref[1]
        for x, y in pts:
            if y < prev_y:
                hv += (ref[0] - x) * (prev_y - y)
                prev_y = y
        return hv
    # m >= 3: slice along the last objective
    pts.sort(key=lambda p: p[-1])
    hv = 0.0
    for i, p in enumerate(pts):
        upper = pts[i + 1][-1] if i + 1 < len(pts) else ref[-1]
        depth = upper - p[-1]
        if depth > 0:
            hv += depth * hypervolume([q[:-1] for q in pts[: i + 1]], ref[:-1])
    return hv


# ------------------------------------------------------------------ input


def feasible(trial: dict) -> bool:
    vals = trial.get("values")
    if not isinstance(vals, list) or not vals:
        return False
    if any(not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) for v in vals):
        return False
    viol = trial.get("violation")
    return not (isinstance(viol, (int, float)) and viol > 0)


class Problem:
    def __init__(self, name: str):
        self.name = name
        self.directions: list[str] | None = None
        self.reference: list[float] | None = None
        self.optimum: float | None = None
        self.optimum_from_file = False
        self.reference_from = "default"
        self.samplers: "OrderedDict[str, dict]" = OrderedDict()

    @property
    def n_obj(self) -> int:
        if self.directions:
            return len(self.directions)
        for s in self.samplers.values():
            for run in s["runs"]:
                for t in run.get("trials", []):
                    if isinstance(t.get("values"), list) and t["values"]:
                        return len(t["values"])
        return 1


def load(paths: list[str]) -> "OrderedDict[str, Problem]":
    problems: "OrderedDict[str, Problem]" = OrderedDict()
    for path in paths:
        try:
            with open(path) as f:
                doc = json.load(f)
        except (OSError, json.JSONDecodeError) as e:
            print(f"samplers_merge: cannot read {path}: {e}", file=sys.stderr)
            sys.exit(2)
        tool = str(doc.get("tool", path))
        for run in doc.get("runs", []):
            name = run.get("problem", "?")
            p = problems.setdefault(name, Problem(name))
            sampler = str(run.get("sampler", "?"))
            entry = p.samplers.get(sampler)
            if entry is not None and entry["tool"] != tool:
                sampler = f"{sampler} ({tool})"
                entry = p.samplers.get(sampler)
            if entry is None:
                entry = p.samplers[sampler] = {"tool": tool, "runs": []}
            entry["runs"].append(run)
        for name, meta in (doc.get("problems") or {}).items():
            p = problems.setdefault(name, Problem(name))
            if not isinstance(meta, dict):
                continue
            dirs = meta.get("directions")
            if isinstance(dirs, list) and dirs:
                dirs = ["max" if str(d).lower().startswith("max") else "min" for d in dirs]
                if p.directions and p.directions != dirs:
                    print(f"samplers_merge: {name}: directions {dirs} in {path} differ from "
                          f"{p.directions} seen before; keeping the first", file=sys.stderr)
                else:
                    p.directions = dirs
            ref = meta.get("hv_reference")
            if isinstance(ref, list) and ref and p.reference is None:
                p.reference = [float(r) for r in ref]
                p.reference_from = "file"
            opt = meta.get("optimum")
            if isinstance(opt, (int, float)) and p.optimum is None:
                p.optimum = float(opt)
                p.optimum_from_file = True
    return problems


# ------------------------------------------------------------------ metrics


def run_metric(run: dict, budget: int, prob: Problem, ref: list[float] | None) -> float | None:
    """Best feasible value (own direction) or HV after `budget` trials; None if the
    run is shorter than the budget; +-inf (worst) when nothing feasible yet."""
    trials = run.get("trials", [])
    if len(trials) < budget:
        return None
    dirs = prob.directions or ["min"] * prob.n_obj
    feas = [t["values"] for t in trials[:budget] if feasible(t) and len(t["values"]) == len(dirs)]
    if len(dirs) == 1:
        if dirs[0] == "max":
            return max((v[0] for v in feas), default=-math.inf)
        return min((v[0] for v in feas), default=math.inf)
    if not feas:
        return -math.inf
    assert ref is not None
    sign = [-1.0 if d == "max" else 1.0 for d in dirs]
    pts = [tuple(s * x for s, x in zip(sign, v)) for v in feas]
    return hypervolume(pts, [s * r for s, r in zip(sign, ref)])


def higher_is_better(prob: Problem) -> bool:
    if prob.n_obj > 1:
        return True
    return bool(prob.directions) and prob.directions[0] == "max"


def summary(values: list[float]) -> tuple[float, float, float]:
    xs = sorted(values)
    return quantile(xs, 0.5), quantile(xs, 0.25), quantile(xs, 0.75)


def base_name(name: str) -> str:
    """Variants such as feedopt's "branin-batch" share the base problem's optimum and reference."""
    for suffix in ("-batch",):
        if name.endswith(suffix) and name[: -len(suffix)] in DEFAULT_OPTIMUM.keys() | DEFAULT_REFERENCE.keys():
            return name[: -len(suffix)]
    return name


def problem_reference(prob: Problem) -> list[float] | None:
    if prob.n_obj < 2:
        return None
    if prob.reference is not None:
        return prob.reference
    base = base_name(prob.name)
    if base in DEFAULT_REFERENCE and len(DEFAULT_REFERENCE[base]) == prob.n_obj:
        prob.reference_from = "default"
        return DEFAULT_REFERENCE[base]
    # No reference anywhere: 1.1 x the worst feasible value of each objective over all runs
    # (in minimisation space), so the table still says something; flagged in the header.
    dirs = prob.directions or ["min"] * prob.n_obj
    sign = [-1.0 if d == "max" else 1.0 for d in dirs]
    worst = [-math.inf] * prob.n_obj
    for s in prob.samplers.values():
        for run in s["runs"]:
            for t in run.get("trials", []):
                if feasible(t) and len(t["values"]) == prob.n_obj:
                    worst = [max(w, sg * v) for w, sg, v in zip(worst, sign, t["values"])]
    if not all(math.isfinite(w) for w in worst):
        return None
    prob.reference_from = "derived (1.1 x worst feasible)"
    return [sg * (w + 0.1 * abs(w) if w != 0 else 1e-9) for sg, w in zip(sign, worst)]


def problem_optimum(prob: Problem, ref: list[float] | None) -> float | None:
    if prob.n_obj == 1:
        if prob.optimum is not None:
            return prob.optimum
        return DEFAULT_OPTIMUM.get(base_name(prob.name))
    # The known HV optima hold for the default reference point only.
    base = base_name(prob.name)
    if base in DEFAULT_OPTIMUM and ref == DEFAULT_REFERENCE.get(base):
        return DEFAULT_OPTIMUM[base]
    return None


def is_optuna(name: str, entry: dict) -> bool:
    return name.startswith("optuna-") or str(entry["tool"]).lower().startswith("optuna")


# ------------------------------------------------------------------ table


def table(prob: Problem, budgets: list[int], tol: float) -> list[str]:
    lines: list[str] = []
    ref = problem_reference(prob)
    n_obj = prob.n_obj
    hib = higher_is_better(prob)
    opt = problem_optimum(prob, ref)
    dirs = prob.directions or ["min"] * n_obj
    max_len = max((len(r.get("trials", [])) for s in prob.samplers.values() for r in s["runs"]), default=0)
    shown = [b for b in budgets if b <= max_len]
    if not shown:
        shown = [max_len] if max_len else []

    if n_obj == 1:
        what = f"best feasible value ({dirs[0]})"
    else:
        what = (f"hypervolume of the feasible front, {n_obj} objectives {dirs}, reference "
                f"{ref if ref is None else [float(f'{r:.6g}') for r in ref]}"
                + ("" if prob.reference_from in ("default", "file") else f" [{prob.reference_from}]"))
    head = f"== {prob.name}: {what}"
    if opt is not None:
        head += f"; optimum {opt:.6g}"
    lines.append(head + " ==")
    if n_obj > 1 and ref is None:
        lines.append("   no reference point and no feasible trial: nothing to measure")
        return lines

    # cells[sampler][budget] = (median, q1, q3, n)
    cells: "OrderedDict[str, dict]" = OrderedDict()
    extra: dict[str, tuple] = {}
    for name, entry in prob.samplers.items():
        runs = entry["runs"]
        cells[name] = {}
        for b in shown:
            vals = [m for m in (run_metric(r, b, prob, ref) for r in runs) if m is not None]
            cells[name][b] = (*summary(vals), len(vals)) if vals else None
        timed = [(r["suggest_s"], len(r.get("trials", []))) for r in runs
                 if isinstance(r.get("suggest_s"), (int, float)) and r.get("trials")]
        ms = 1000 * sum(s / n for s, n in timed) / len(timed) if timed else None
        walls = sorted(r["wall_s"] for r in runs if isinstance(r.get("wall_s"), (int, float)))
        extra[name] = (len(runs), ms, quantile(walls, 0.5) if walls else None)

    def cell(c) -> str:
        if c is None:
            return "n/a"
        med, q1, q3, _ = c
        return f"{fmt(med)} [{fmt(q1)}, {fmt(q3)}]"

    header = ["sampler", "runs"] + [f"after {b}" for b in shown]
    last = shown[-1] if shown else None
    if opt is not None and last is not None:
        header.append(f"gap@{last}")
    any_wall = any(extra[n][2] is not None for n in extra)
    any_ms = any(extra[n][1] is not None for n in extra)
    header += (["suggest ms/trial"] if any_ms else []) + (["wall s/run"] if any_wall else [])
    rows = []
    for name in cells:
        n_runs, ms, wall = extra[name]
        row = [name, str(n_runs)] + [cell(cells[name][b]) for b in shown]
        if opt is not None and last is not None:
            c = cells[name][last]
            gap = None
            if c is not None and math.isfinite(c[0]):
                gap = (opt - c[0]) if hib else (c[0] - opt)
            row.append(fmt(gap))
        if any_ms:
            row.append(f"{ms:.3g}" if ms is not None else "")
        if any_wall:
            row.append(f"{wall:.3g}" if wall is not None else "")
        rows.append(row)
    widths = [max(len(r[i]) for r in [header] + rows) for i in range(len(header))]
    def line(r):
        return "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))).rstrip()
    lines.append(line(header))
    lines.append("  ".join("-" * w for w in widths))
    lines += [line(r) for r in rows]

    if n_obj == 1:
        lines += reach_line(prob, opt, 0.01) + reach_line(prob, opt, 0.001)

    # verdict: feedopt auto vs Optuna's default, at every budget from VERDICT_FROM on
    autos = [n for n, e in prob.samplers.items() if n == "auto" or (n.startswith("auto (") and not is_optuna(n, e))]
    optunas = [n for n, e in prob.samplers.items() if is_optuna(n, e)]
    vb = [b for b in shown if b >= VERDICT_FROM]
    if not autos or not optunas:
        missing = ", ".join(x for x, have in (("no runs of feedopt's auto", autos), ("no Optuna runs", optunas)) if not have)
        lines.append(f"verdict {prob.name}: cannot compare: {missing}")
        return lines
    if not vb:
        lines.append(f"verdict {prob.name}: cannot compare, no budget >= {VERDICT_FROM} reached (max {max_len} trials)")
        return lines
    a = autos[0]
    for o in optunas:
        worse, detail, unreached = [], [], []
        for b in vb:
            ca, co = cells[a][b], cells[o][b]
            if ca is None or co is None:
                unreached.append(b)
                continue
            ma, mo = ca[0], co[0]
            # medians carry the "no feasible yet" sentinels (+inf for min, -inf for HV/max),
            # which order correctly; two sides with nothing feasible tie.
            slack = tol * max(1.0, abs(mo)) if math.isfinite(mo) else 0.0
            ok = (ma >= mo - slack) if hib else (ma <= mo + slack)
            detail.append(f"{b}: {fmt(ma)} vs {fmt(mo)}")
            if not ok:
                worse.append(b)
        if unreached:
            detail.append(f"not reached by both: {', '.join(map(str, unreached))}")
        if len(unreached) == len(vb):
            verdict = "cannot compare, no budget >= %d reached by both" % VERDICT_FROM
        elif worse:
            verdict = f"NO (behind at {', '.join(map(str, worse))})"
        else:
            verdict = "YES"
        lines.append(f"verdict {prob.name}: feedopt {a} median at least as good as {o} at every budget "
                     f"from {VERDICT_FROM}: {verdict}  [{'; '.join(detail)}]")
    return lines


def reach_line(prob: Problem, opt: float | None, tol: float = 0.01) -> list[str]:
    """Median trials (over seeds) until the best feasible value is within `tol`
    (relative) of the best known: the optimum when known, else the best any run found."""
    sign = -1.0 if (prob.directions or ["min"])[0] == "max" else 1.0
    values = [sign * t["values"][0] for s in prob.samplers.values() for r in s["runs"]
              for t in r.get("trials", []) if feasible(t)]
    if not values:
        return []
    best = sign * opt if opt is not None else min(values)
    goal = best + tol * abs(best)
    parts = []
    for name, entry in prob.samplers.items():
        need = []
        for r in entry["runs"]:
            trials = r.get("trials", [])
            hit = next((i + 1 for i, t in enumerate(trials) if feasible(t) and sign * t["values"][0] <= goal), None)
            need.append(hit if hit is not None else math.inf)
        need.sort()
        med = quantile(need, 0.5) if need else math.inf
        longest = max((len(r.get("trials", [])) for r in entry["runs"]), default=0)
        parts.append(f"{name} {fmt(med) if math.isfinite(med) else f'>{longest}'}")
    what = "optimum" if opt is not None else "best known"
    return [f"trials to within {tol:.1%} of the {what} ({fmt(sign * best)}), median over seeds: " + ", ".join(parts)]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("files", nargs="+", metavar="FILE")
    ap.add_argument("--budgets", default=",".join(map(str, BUDGETS)), help="comma-separated trial counts")
    ap.add_argument("--tol", type=float, default=0.0,
                    help="relative tolerance for 'at least as good' in the verdict (default 0: exact)")
    args = ap.parse_args()
    if hasattr(signal, "SIGPIPE"):
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)  # `| head` ends quietly
    budgets = sorted({int(b) for b in args.budgets.split(",") if b.strip()})
    problems = load(args.files)
    if not problems:
        print("samplers_merge: no runs in the given files", file=sys.stderr)
        return 1
    out: list[str] = []
    for prob in problems.values():
        if not prob.samplers:
            continue
        out += table(prob, budgets, args.tol)
        out.append("")
    print("\n".join(out).rstrip())
    return 0


if __name__ == "__main__":
    sys.exit(main())
