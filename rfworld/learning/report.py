"""``report RUNS_DIR``: markdown tables in the layout of TGUL's tables 1 and 2 from evaluation JSONs.

Every ``*.json`` under the directory whose ``kind`` is ``evaluation`` (written by ``evaluate
--out``) is one cell source. One table per setting (fixed feature, fine-tune), training split
(labelled fraction) and training settings (runs of another width or length apart; seeds
together): rows are the pretraining methods the tasks started from (``random`` for random init),
columns the tasks' metrics that some run has (the mean, +- its standard error over two or more
runs), and a second column group gives the relative improvement over random init (pose error:
lower is better). Where runs of an init and of random init share
seeds (``config.seed`` of the evaluated checkpoint), a paired table gives, per metric, how many
seeds the init is ahead in, the mean paired difference and an exact sign-flip test's p-value. One bar
chart per task compares the methods.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np

from rfworld.datasets.atomic import atomic_write, atomic_write_text
from rfworld.errors import InputError

COLUMNS = (
    ("pose", "mean_error_mm", "pose error [mm]", False),
    ("pose", "root_relative_error_mm", "pose root-relative [mm]", False),
    ("pose", "root_error_mm", "pose root [mm]", False),
    ("pose", "on_person_error_mm", "pose, box on person [mm]", False),
    ("action", "map_at_0.1", "action mAP@0.1", True),
    ("action", "map_at_0.5", "action mAP@0.5", True),
    ("reid", "map", "re-ID mAP", True),
    ("reid", "cmc_1", "re-ID CMC-1", True),
)
"""(task, metric key, heading, higher is better)."""


def collect(runs_dir: str | Path) -> list[dict]:
    """Every evaluation result under ``runs_dir``."""
    out = []
    for path in sorted(Path(runs_dir).rglob("*.json")):
        try:
            doc = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        if isinstance(doc, dict) and doc.get("kind") == "evaluation":
            out.append({**doc, "path": str(path)})
    return out


EXACT_SEEDS = 16
"""Seeds up to which the paired sign-flip test enumerates every sign pattern."""
SAMPLED_PATTERNS = 1 << 16
"""Sign patterns of the sampled test beyond ``EXACT_SEEDS`` seeds."""


def paired_comparison(ours: dict[int, float], base: dict[int, float], higher: bool) -> dict | None:
    """``ours`` against ``base`` over the seeds both have (value per seed): n, ahead (seeds where
    ours is better), mean_diff (ours - base, mean over seeds), sem (its standard error; None for
    one seed) and p_value (two-sided sign-flip test of the paired differences: the share of the
    2^n sign patterns whose mean is at least as far from 0, exact up to ``EXACT_SEEDS`` seeds,
    beyond that over ``SAMPLED_PATTERNS`` patterns drawn with a fixed seed, the observed one
    counted in). None without a shared seed."""
    seeds = sorted(set(ours) & set(base))
    if not seeds:
        return None
    d = np.array([ours[k] - base[k] for k in seeds], np.float64)
    n = len(d)
    ahead = int(np.sum(d > 0) if higher else np.sum(d < 0))
    if n <= EXACT_SEEDS:
        signs = np.array(list(itertools.product((1.0, -1.0), repeat=n)))
    else:
        drawn = np.random.default_rng(0).choice((1.0, -1.0), size=(SAMPLED_PATTERNS - 1, n))
        signs = np.vstack([np.ones((1, n)), drawn])
    flipped = np.abs(signs @ d) / n
    p_value = float(np.mean(flipped >= abs(d.mean()) - 1e-12))
    sem = float(d.std(ddof=1) / np.sqrt(n)) if n > 1 else None
    return {"n": n, "ahead": ahead, "mean_diff": float(d.mean()), "sem": sem, "p_value": p_value}


def _fmt(v, sem: float | None = None) -> str:
    """A cell: ``v`` (1 decimal from 10 up, else 3), and ``+- sem`` when given."""
    if v is None:
        return "-"
    digits = 1 if abs(v) >= 10 else 3
    return f"{v:.{digits}f}" + ("" if sem is None else f" ± {sem:.{digits}f}")


def _sem(values: list[float]) -> float | None:
    """Standard error of the mean of ``values`` (None for fewer than two)."""
    if len(values) < 2:
        return None
    return float(np.std(values, ddof=1) / np.sqrt(len(values)))


GROUP_IGNORED = ("seed", "num_workers", "memory_format", "cudnn_algorithms", "split")
"""Training settings that do not separate runs into tables: the seed (runs of one setting with
other seeds are averaged), the machine's layout choices, and the split (tables are per split)."""


def _config_groups(results: list[dict]) -> list[str]:
    """Each result's table label: the training settings (``config``) that differ among the
    results, as ``name value`` pairs (``""`` where none differ), so that runs of another width or
    length are not averaged as if they were seeds."""
    configs = [r.get("config") or {} for r in results]
    keys = sorted({k for c in configs for k in c} - set(GROUP_IGNORED))
    varying = [k for k in keys if len({json.dumps(c.get(k), sort_keys=True) for c in configs}) > 1]
    return [", ".join(f"{k} {c.get(k)}" for k in varying) for c in configs]


def build_report(runs_dir: str | Path, out: str | Path | None = None) -> Path:
    """Writes ``report.md`` (default: in ``runs_dir``) and ``report_<task>.png``; returns the path.

    Raises:
      InputError: no evaluation results under ``runs_dir``.
    """
    results = collect(runs_dir)
    if not results:
        raise InputError(f"{runs_dir}: holds no evaluation JSON (a task evaluation's result)")
    path = Path(out) if out else Path(runs_dir) / "report.md"
    runs, by_seed, floors, starts = _gather(results)
    tables = {
        key: {name: {k: float(np.mean(v)) for k, v in row.items()} for name, row in rows.items()}
        for key, rows in runs.items()
    }
    spread = {
        key: {name: {k: _sem(v) for k, v in row.items()} for name, row in rows.items()}
        for key, rows in runs.items()
    }
    counts = {
        key: {name: max(len(v) for v in row.values()) for name, row in rows.items() if row}
        for key, rows in runs.items()
    }
    lines = [
        "# Downstream results",
        "",
        f"From {len(results)} evaluation files under `{runs_dir}`.",
        "",
    ]
    for key, rows in sorted(tables.items()):
        lines += _table_lines(key, rows, spread, counts, by_seed, floors, starts)
    lines += [
        "Relative improvement: (metric - random) / random, and (random - error) / random for the "
        "pose errors, so positive is better everywhere. Each cell is the mean over the `runs` "
        "evaluations of that init (seeds), +- its standard error where there are two or more. "
        "Runs whose training settings differ (other than the seed) are in separate tables.",
        "",
    ]
    for task in sorted({c[0] for c in COLUMNS}):
        png = path.with_name(f"report_{task}.png")
        if _plot(tables, task, png):
            lines.append(f"![{task}]({png.name})")
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def _gather(results: list[dict]) -> tuple[dict, dict, dict, dict]:
    """The evaluations by table key (setting, split, config group) and init label: every run's
    values per (task, metric), the same per seed, the mean-pose floors and the pose head's
    starting points."""
    # (setting, split) -> init -> (task, metric) -> values of every run (seeds average)
    runs: dict[tuple[str, str], dict[str, dict]] = {}
    # (setting, split) -> init -> (task, metric) -> seed -> values
    by_seed: dict[tuple[str, str], dict[str, dict]] = {}
    floors: dict[tuple[str, str], list[float]] = {}
    starts: dict[tuple[str, str], list[tuple[float, float, float]]] = {}  # the pose head's start
    labels = _init_labels(results)
    groups = _config_groups(results)
    for r, label, group in zip(results, labels, groups, strict=True):
        key = (r.get("setting") or "?", r.get("train_split") or "train", group)
        row = runs.setdefault(key, {}).setdefault(label, {})
        seeded = by_seed.setdefault(key, {}).setdefault(label, {})
        seed = (r.get("config") or {}).get("seed")
        for task, metric, _, _ in COLUMNS:
            if r["task"] == task and metric in r["metrics"]:
                row.setdefault((task, metric), []).append(float(r["metrics"][metric]))
                if seed is not None:
                    per = seeded.setdefault((task, metric), {})
                    per.setdefault(int(seed), []).append(float(r["metrics"][metric]))
        if "mean_pose_root_relative_error_mm" in r["metrics"]:
            floors.setdefault(key, []).append(
                float(r["metrics"]["mean_pose_root_relative_error_mm"])
            )
        if "box_mean_pose_error_mm" in r["metrics"]:
            starts.setdefault(key, []).append(
                (
                    r["metrics"]["box_mean_pose_error_mm"],
                    r["metrics"]["box_mean_pose_root_error_mm"],
                    r["metrics"].get("on_person_box_mean_pose_error_mm", np.nan),
                )
            )
    return runs, by_seed, floors, starts


def _table_lines(key, rows, spread, counts, by_seed, floors, starts) -> list[str]:
    """The Markdown lines of one table (``key`` = setting, split, config group): a row per
    init with the gains against random init, the paired-seed lines and the floors under it."""
    lines: list[str] = []
    setting, split, group = key
    title = {"fixed": "Fixed feature extractor", "finetune": "Fine-tune"}.get(setting, setting)
    lines += [f"## {title}, trained on `{split}`" + (f", {group}" if group else ""), ""]
    # Only the metrics some run of this table has.
    columns = [c for c in COLUMNS if any(c[:2] in vals for vals in rows.values())]
    heads = [c[2] for c in columns]
    lines.append(
        "| init | runs | "
        + " | ".join(heads)
        + " | "
        + " | ".join(f"vs random: {h}" for h in heads)
        + " |"
    )
    lines.append("|---" * (2 + 2 * len(columns)) + "|")
    base = rows.get("random", {})
    order = ["random"] + sorted(k for k in rows if k != "random")
    for name in [n for n in order if n in rows]:
        vals = rows[name]
        sems = spread[key][name]
        cells = [_fmt(vals.get((t, m)), sems.get((t, m))) for t, m, _, _ in columns]
        rel = []
        for t, m, _, higher in columns:
            v, b = vals.get((t, m)), base.get((t, m))
            if v is None or b is None or b == 0 or name == "random":
                rel.append("-")
            else:
                gain = (v - b) / abs(b) if higher else (b - v) / abs(b)
                rel.append(f"{100 * gain:+.1f} %")
        n = counts[key].get(name, 0)
        lines.append(f"| {name} | {n} | " + " | ".join(cells) + " | " + " | ".join(rel) + " |")
    lines.append("")
    lines += _paired_lines(by_seed.get(key, {}))
    if key in floors:
        floor = float(np.mean(floors[key]))
        lines += [
            f"Mean training pose (no model), root-relative: {_fmt(floor)} mm; a root-relative "
            "error at or above it means the body's shape was not learned.",
            "",
        ]
    if key in starts:
        error, root, near = np.mean(starts[key], axis=0)
        on_person = (
            ""
            if np.isnan(near)
            else f", on the frames whose box is on the person {_fmt(float(near))} mm"
        )
        lines += [
            f"The pose head's starting point (the mean training pose at every box, no "
            f"features): {_fmt(float(error))} mm, root {_fmt(float(root))} mm{on_person}; a "
            "pose error at or above it means the head did not learn where the body is in its "
            "box.",
            "",
        ]
    return lines


def _init_labels(results: list[dict]) -> list[str]:
    """Each result's row: its init's pretraining method (``random`` for random init), or, where
    runs start from more than one checkpoint of a method (e.g. pretraining seeds), the method and
    the checkpoint's run directory, ``inpaint_tgul (inpaint_tgul_seed1)`` (its whole path where two
    share a name), so that each pretraining run is compared with random init on its own.
    Checkpoints are told apart by path (the evaluation's ``init``; in evaluations before it, the
    pose metrics' ``init``)."""
    methods, inits = [], []
    for r in results:
        methods.append(r.get("init_method") or "random")
        inits.append(Path(str(r.get("init") or (r.get("metrics") or {}).get("init"))))
    sources: dict[str, set[Path]] = {}
    for method, init in zip(methods, inits, strict=True):
        sources.setdefault(method, set()).add(init)
    labels = []
    for method, init in zip(methods, inits, strict=True):
        named = sources[method]
        if method == "random" or len(named) == 1:
            labels.append(method)
        elif sum(p.parent.name == init.parent.name for p in named) > 1:
            labels.append(f"{method} ({init.parent})")
        else:
            labels.append(f"{method} ({init.parent.name})")
    return labels


def _paired_lines(rows: dict[str, dict]) -> list[str]:
    """The paired-by-seed table of one (setting, split): every init against random init."""
    base = rows.get("random", {})
    out = []
    for name in sorted(k for k in rows if k != "random"):
        for (task, metric), per in sorted(rows[name].items()):
            if (task, metric) not in base:
                continue
            higher = next(c[3] for c in COLUMNS if c[:2] == (task, metric))
            heading = next(c[2] for c in COLUMNS if c[:2] == (task, metric))
            mean = {k: float(np.mean(v)) for k, v in per.items()}
            ref = {k: float(np.mean(v)) for k, v in base[(task, metric)].items()}
            c = paired_comparison(mean, ref, higher)
            if c is None:
                continue
            if not out:
                out = [
                    "Paired by seed against random init (difference = init - random; exact "
                    "two-sided sign-flip test):",
                    "",
                    "| init | metric | seeds | ahead in | mean difference | standard error | p |",
                    "|---|---|---|---|---|---|---|",
                ]
            sem = "-" if c["sem"] is None else f"{c['sem']:.2f}"
            out.append(
                f"| {name} | {heading} | {c['n']} | {c['ahead']} | {c['mean_diff']:+.2f} | "
                f"{sem} | {c['p_value']:.3f} |"
            )
    return out + [""] if out else []


def _plot(tables, task: str, png: Path) -> bool:
    cols = [c for c in COLUMNS if c[0] == task]
    series = []
    for (setting, split, group), rows in sorted(tables.items()):
        for name, vals in sorted(rows.items()):
            v = vals.get((cols[0][0], cols[0][1]))
            if v is not None:
                where = f"{setting}/{split}" + (f"\n{group}" if group else "")
                series.append((f"{name}\n{where}", v))
    if not series:
        return False
    import io

    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(max(4.0, 0.9 * len(series) + 1), 3.2), dpi=100)
    ax = fig.add_subplot()
    ax.bar(range(len(series)), [v for _, v in series], color="#4c72b0")
    ax.set_xticks(range(len(series)), [n for n, _ in series], fontsize=6)
    ax.set_ylabel(cols[0][2], fontsize=8)
    ax.set_title(task, fontsize=9)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})

    def write(tmp: str) -> None:
        Path(tmp).write_bytes(buf.getvalue())

    atomic_write(png, write)
    return True
