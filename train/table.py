"""The paper's table from a ``junction reproduce`` output directory: table.json, table.md, figures.

Convergence iteration of a run: the first iteration after which the 10-update average reward
(``mean_reward_10`` of ``progress.csv``) stays within 5 % of its final value (of ``|final|``) up
to the end of training. The paper reports convergence in env steps (T-junction: curricula 6 M,
PPO 8.25 M; four-way: curriculum 1 7.25 M, curriculum 2 8.5 M, PPO 9.25 M); the table gives both.
"""

from __future__ import annotations

import csv
import json
import math
import warnings
from pathlib import Path

import numpy as np

from generate.layouts import LAYOUTS
from sumo_net.jsonio import read_json

METHODS = ("none", "c1", "c2")
BASELINES = ("ttc", "random")
LABELS = {"none": "PPO", "c1": "Curriculum 1", "c2": "Curriculum 2", "ttc": "TTC", "random": "Random"}
COLORS = {"none": "tab:blue", "c1": "tab:orange", "c2": "tab:green", "ttc": "tab:purple", "random": "tab:gray"}
#: The paper's success rates on the test split [%] and its convergence [env steps] ("start converging
#: around", its training-curve paragraphs), per layout (generate/layouts.py). Its T-junction is CommonRoad's
#: ZAM_Tjunction (``zam-tjunction``); the generated ``t-junction`` is shown beside the same figures.
PAPER_SUCCESS = {kind: f.paper_success for kind, f in LAYOUTS.items()}
PAPER_CONVERGENCE = {kind: f.paper_convergence for kind, f in LAYOUTS.items()}
CONVERGENCE_TOLERANCE = 0.05
#: Issue 12's acceptance: every goal direction of every run at this success rate or more (test split).
DIRECTION_FLOOR = 0.80


def read_curve(run_dir: Path) -> dict[str, list[float]]:
    """``progress.csv`` as columns: iteration, timesteps, reward10, success."""
    cols: dict[str, list[float]] = {"iteration": [], "timesteps": [], "reward10": [], "success": []}
    with (Path(run_dir) / "progress.csv").open(newline="") as f:
        for row in csv.DictReader(f):
            cols["iteration"].append(int(row["iteration"]))
            cols["timesteps"].append(int(row["timesteps"]))
            cols["reward10"].append(float(row["mean_reward_10"]))
            cols["success"].append(float(row["success_rate"]))
    return cols


def convergence(
    iterations: list[int], timesteps: list[int], reward10: list[float], tolerance: float = CONVERGENCE_TOLERANCE
) -> tuple[int | None, int | None]:
    """(iteration, env steps) after which ``reward10`` stays within ``tolerance * |final|`` of its
    final value; (None, None) for an empty curve or a NaN final value."""
    if not reward10 or math.isnan(reward10[-1]):
        return None, None
    final = reward10[-1]
    band = tolerance * abs(final)
    first = len(reward10) - 1
    for i in range(len(reward10) - 1, -1, -1):
        if not abs(reward10[i] - final) <= band:  # NaN is outside
            break
        first = i
    return iterations[first], timesteps[first]


def _time_outs(report: dict) -> dict:
    """``time_outs`` and ``episodes`` of a report that counts its outcomes (nothing otherwise)."""
    outcomes = report.get("outcomes")
    if not outcomes:
        return {}
    return {"time_outs": outcomes.get("time_out", 0), "episodes": report.get("episodes", sum(outcomes.values()))}


def _stats(values: list[float]) -> dict:
    a = np.asarray(values, dtype=float)
    return {
        "best": float(a.max()),
        "mean": float(a.mean()),
        "sd": float(a.std(ddof=1)) if len(a) > 1 else 0.0,
        "min": float(a.min()),
        "n": len(a),
    }


def _by_goal_mean(reports: list[dict]) -> dict[str, float]:
    goals = sorted({g for r in reports for g in r.get("by_goal", {})})
    return {
        g: float(np.mean([r["by_goal"][g]["success_rate"] for r in reports if g in r.get("by_goal", {})]))
        for g in goals
    }


def method_entry(runs: list[dict]) -> dict:
    """Aggregate of one layout and method over seeds; ``runs``: dicts with seed, report, run_dir."""
    seeds = []
    for r in runs:
        curve = read_curve(Path(r["run_dir"]))
        it, steps = convergence(curve["iteration"], curve["timesteps"], curve["reward10"])
        seeds.append(
            {
                "seed": r["seed"],
                "run": Path(r["run_dir"]).name,
                "success_rate": r["report"]["success_rate"],
                "by_goal": {g: v["success_rate"] for g, v in r["report"].get("by_goal", {}).items()},
                **_time_outs(r["report"]),
                "convergence_iteration": it,
                "convergence_timesteps": steps,
                "iterations": curve["iteration"][-1] if curve["iteration"] else 0,
            }
        )
    entry = {
        "success": _stats([s["success_rate"] for s in seeds]),
        "by_goal": _by_goal_mean([r["report"] for r in runs]),
        "seeds": seeds,
    }
    preds = [r["report"]["pred"] for r in runs if "pred" in r["report"]]
    if preds:
        outcomes = sorted({o for p in preds for o in p["by_outcome"]})
        entry["pred"] = {
            "mean": float(np.mean([p["mean"] for p in preds])),
            "std": float(np.mean([p["std"] for p in preds])),
            "by_outcome": {
                o: float(np.mean([p["by_outcome"][o] for p in preds if o in p["by_outcome"]])) for o in outcomes
            },
        }
    return entry


def build_table(layouts: dict[str, dict], meta: dict) -> dict:
    """``layouts``: {layout: {"runs": {method: [run dicts]}, "baselines": {name: report}}}."""
    out = {
        **meta,
        "convergence_definition": f"first iteration after which mean_reward_10 stays within "
        f"{CONVERGENCE_TOLERANCE:.0%} of |final value|",
        "layouts": {},
    }
    for layout, parts in layouts.items():
        rows = {}
        for name, report in parts["baselines"].items():
            rows[name] = {
                "success": _stats([report["success_rate"]]),
                "by_goal": _by_goal_mean([report]),
                "paper": PAPER_SUCCESS.get(layout, {}).get(name),
            }
        for method, runs in parts["runs"].items():
            rows[method] = {
                **method_entry(runs),
                "paper": PAPER_SUCCESS.get(layout, {}).get(method),
                "paper_convergence": PAPER_CONVERGENCE.get(layout, {}).get(method),
            }
        out["layouts"][layout] = rows
    return out


def _pct(x: float | None) -> str:
    return "" if x is None else f"{100 * x:.2f}"


def render_markdown(table: dict) -> str:
    lines = [
        "# Reproduction of the paper's table",
        "",
        f"Success rate on the test split [%]; best / mean ± sd / min over seeds {table.get('seeds')}. "
        f"Convergence: {table['convergence_definition']}.",
        "",
    ]
    if table.get("overrides"):
        lines += ["Overrides: " + ", ".join(f"`{k}={v}`" for k, v in table["overrides"].items()), ""]
    if table.get("pending"):
        lines += [f"Not in this table yet ({len(table['pending'])}): " + ", ".join(table["pending"]) + ".", ""]
    for layout, rows in table["layouts"].items():
        goals = sorted({g for r in rows.values() for g in r["by_goal"]})
        lines += [
            f"## {layout}",
            "",
            "| method | best | mean ± sd | min | paper |"
            + "".join(f" goal {g} |" for g in goals)
            + " convergence [iteration / M steps] | paper convergence |",
            "|---" * (7 + len(goals)) + "|",
        ]
        for name in (*BASELINES, *METHODS):
            if name not in rows:
                continue
            r, s = rows[name], rows[name]["success"]
            conv = "; ".join(_conv(x) for x in r.get("seeds", []))
            paper = "" if r["paper"] is None else f"{r['paper']:.2f}"
            spread = f"{_pct(s['mean'])} ± {_pct(s['sd'])}" if s["n"] > 1 else _pct(s["mean"])
            if name in METHODS and s["n"] < len(table.get("seeds") or ()):
                spread += f" ({s['n']} of {len(table['seeds'])} seeds)"
            lines.append(
                f"| {LABELS[name]} | {_pct(s['best'])} | {spread} | {_pct(s['min'])} | {paper} |"
                + "".join(f" {_pct(r['by_goal'].get(g))} |" for g in goals)
                + f" {conv} | {r.get('paper_convergence') or ''} |"
            )
        if "pred" in rows.get("c2", {}):
            p = rows["c2"]["pred"]
            by = ", ".join(f"{o} {v:.3f}" for o, v in p["by_outcome"].items())
            lines += ["", f"Curriculum 2 pred (confidence): mean {p['mean']:.3f}, sd {p['std']:.3f}; by outcome: {by}"]
        lines += _run_rows(rows)
        lines.append("")
    return "\n".join(lines)


def _conv(x: dict) -> str:
    if x["convergence_iteration"] is None:
        return "n/a"
    return f"{x['convergence_iteration']} / {x['convergence_timesteps'] / 1e6:.2f}"


def _run_rows(rows: dict) -> list[str]:
    """Every run of a layout, with its weakest direction, and how many keep every direction at
    :data:`DIRECTION_FLOOR` (the acceptance of issue 12)."""
    runs = [x for name in METHODS if name in rows for x in rows[name].get("seeds", [])]
    if not runs:
        return []
    goals = sorted({g for x in runs for g in x["by_goal"]})
    lines = [
        "",
        "Every run:",
        "",
        "| run | success |" + "".join(f" goal {g} |" for g in goals) + " weakest | time-outs | convergence |",
        "|---" * (5 + len(goals)) + "|",
    ]
    below, unknown = [], []
    for x in runs:
        weakest = min(x["by_goal"], key=x["by_goal"].get) if x["by_goal"] else None
        if weakest is None:
            unknown.append(x["run"])  # a report without directions cannot meet the floor
        elif x["by_goal"][weakest] < DIRECTION_FLOOR:
            below.append(f"{x['run']} ({weakest} {_pct(x['by_goal'][weakest])})")
        worst = "" if weakest is None else f"{weakest} {_pct(x['by_goal'][weakest])}"
        waited = f"{x['time_outs']} of {x['episodes']}" if "time_outs" in x else ""  # tables older than the field
        lines.append(
            f"| {x['run']} | {_pct(x['success_rate'])} |"
            + "".join(f" {_pct(x['by_goal'].get(g))} |" for g in goals)
            + f" {worst} | {waited} | {_conv(x)} |"
        )
    lines += [
        "",
        f"Every direction at {DIRECTION_FLOOR:.0%} or more: {len(runs) - len(below) - len(unknown)} of "
        f"{len(runs)} runs"
        + (f"; below it: {', '.join(below)}" if below else "")
        + (f"; no directions in the report: {', '.join(unknown)}" if unknown else "")
        + ".",
    ]
    return lines


def plot_layout(layout: str, rows: dict, runs: dict[str, list[dict]], out_dir: Path) -> list[Path]:
    """Training curves (mean over seeds, min-max band) and success bars (a point per seed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    fig, (ax_r, ax_s) = plt.subplots(1, 2, figsize=(11, 4.2))
    for method, method_runs in runs.items():
        curves = [read_curve(Path(r["run_dir"])) for r in method_runs]
        n = min(len(c["timesteps"]) for c in curves)
        if n == 0:
            continue
        steps = np.asarray(curves[0]["timesteps"][:n])
        for ax, key in ((ax_r, "reward10"), (ax_s, "success")):
            ys = np.asarray([c[key][:n] for c in curves])
            with warnings.catch_warnings():  # an iteration in which no episode ended is NaN: no point drawn
                warnings.simplefilter("ignore", RuntimeWarning)
                ax.plot(steps, np.nanmean(ys, axis=0), color=COLORS[method], label=LABELS[method])
                ax.fill_between(steps, np.nanmin(ys, axis=0), np.nanmax(ys, axis=0), color=COLORS[method], alpha=0.2)
    ax_r.set(xlabel="environment steps", ylabel="mean episode reward (10-update average)", title=f"{layout}: training")
    ax_s.set(xlabel="environment steps", ylabel="train success rate", ylim=(0, 1), title=f"{layout}: train success")
    for ax in (ax_r, ax_s):
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:  # no curve yet (no run has a progress row): no legend
            ax.legend(fontsize=8)
    fig.tight_layout()
    curves_png = out_dir / f"{layout}-training.png"
    _save(fig, curves_png)
    fig, ax = plt.subplots(figsize=(6, 4.2))
    names = [n for n in (*BASELINES, *METHODS) if n in rows]
    for i, name in enumerate(names):
        r = rows[name]
        ax.bar(i, 100 * r["success"]["best"], color=COLORS[name], alpha=0.8)
        seeds = [100 * s["success_rate"] for s in r.get("seeds", [])]
        ax.scatter([i] * len(seeds), seeds, color="black", s=14, zorder=3)
        if r["paper"] is not None:
            ax.scatter([i], [r["paper"]], marker="_", s=400, color="red", zorder=4)
    ax.set_xticks(range(len(names)), [LABELS[n] for n in names])
    ax.set(ylabel="test success [%] (bar: best seed, dots: seeds, red: paper)", ylim=(0, 105), title=layout)
    fig.tight_layout()
    bars_png = out_dir / f"{layout}-success.png"
    _save(fig, bars_png)
    return [curves_png, bars_png]


def _save(fig, path: Path) -> None:
    import io

    import matplotlib.pyplot as plt

    try:
        buf = io.BytesIO()
        fig.savefig(buf, dpi=120, format=path.suffix.lstrip(".") or "png")
        write_if_changed(path, buf.getvalue())
    finally:
        plt.close(fig)


def write_if_changed(path: Path, data: str | bytes) -> bool:
    """Write ``data`` to ``path`` atomically unless the file holds exactly that already (then its bytes
    and mtime stay as they were); returns whether it wrote."""
    from sumo_net.atomic import atomic_write

    data = data.encode("utf-8") if isinstance(data, str) else data
    try:
        if Path(path).read_bytes() == data:
            return False
    except OSError:
        pass
    atomic_write(path, data)
    return True


#: keys of table.json that name how it was made, not what it says: a table equal in everything else is kept
_PROVENANCE = ("command",)


def write_table(table: dict, out_dir: Path) -> None:
    """``table.json`` and ``table.md`` in ``out_dir``, each written atomically, and each only if its content
    changed (``table.json``'s ``command``, the command that wrote it, does not count)."""
    path = out_dir / "table.json"
    try:
        old = read_json(path, ValueError)
    except ValueError:  # none yet, or unreadable: written anew
        old = None
    same = isinstance(old, dict) and {k: v for k, v in old.items() if k not in _PROVENANCE} == {
        k: v for k, v in json.loads(json.dumps(table)).items() if k not in _PROVENANCE
    }
    if not same:
        write_if_changed(path, json.dumps(table, indent=1) + "\n")
    write_if_changed(out_dir / "table.md", render_markdown(table))
