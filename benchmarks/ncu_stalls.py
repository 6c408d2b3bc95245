"""Where a kernel's warps wait, from Nsight Compute's source page (``gpu/profile_render.sh``).

    python benchmarks/ncu_stalls.py source_trace_paths_cuda_sass.csv.xz --out stalls.json

Reads the CSV that ``ncu --import R --page source --csv --print-source cuda,sass`` writes (xz or
plain): per source file a block of rows, a row per source line (its totals) followed by the rows of
its instructions. Sums the warp stall samples of the line rows: per stall reason, per file, and the
``--top`` lines with the most samples and each one's three main reasons, as fractions [1] of all
samples. A sample is one warp seen at one instruction at a sampling tick, so the fractions say where
the kernel's resident warps spend their time.
"""

from __future__ import annotations

import argparse
import collections
import csv
import io
import lzma
import os
import sys

SAMPLES = "Warp Stall Sampling (All Samples)"


def _rows(path: str) -> list[list[str]]:
    opener = lzma.open if path.endswith(".xz") else open
    with opener(path, "rb") as f:
        return list(csv.reader(io.TextIOWrapper(f, "utf-8")))


def _number(text: str) -> float:
    try:
        return float(text.replace(",", ""))
    except ValueError:
        return 0.0


def stalls(path: str, top: int = 20) -> dict:
    """The stall breakdown of the source page in ``path`` (see the module's docstring).

    Raises:
      ValueError: no header row with the warp stall samples (not a ``cuda,sass`` source page).
    """
    rows = _rows(path)
    header = next((r for r in rows if r[:1] == ["Line No"] and SAMPLES in r), None)
    if header is None:
        raise ValueError(f"{path}: no '{SAMPLES}' column; write it with --print-source cuda,sass")
    column = {}
    for i, name in enumerate(header):
        column.setdefault(name, i)  # the line's "Source" first, the instruction's after it
    reasons = [h for h in column if h.startswith("stall_") and "Not Issued" not in h]
    by_reason: collections.Counter = collections.Counter()
    by_file: collections.Counter = collections.Counter()
    by_line: collections.Counter = collections.Counter()
    line_reasons: dict = collections.defaultdict(collections.Counter)
    text = {}
    file = None
    for r in rows:
        if r[:1] == ["File Path"]:
            file = os.path.basename(r[1])
            continue
        # A line's own row: its number, its text, and "-" for an address.
        if len(r) < len(header) or r[0] in ("", "Line No") or r[2] != "-":
            continue
        key = (file, int(r[0]))
        n = _number(r[column[SAMPLES]])
        by_file[file] += n
        by_line[key] += n
        text[key] = r[1].strip()
        for reason in reasons:
            v = _number(r[column[reason]])
            by_reason[reason] += v
            line_reasons[key][reason] += v
    total = sum(by_file.values())
    share = 1.0 / total if total else 0.0
    return {
        "source": path,
        "samples": total,
        "by_reason": {k: v * share for k, v in by_reason.most_common() if v},
        "by_file": {k: v * share for k, v in by_file.most_common()},
        "top_lines": [
            {
                "file": f,
                "line": line,
                "text": text[f, line],
                "share": n * share,
                "reasons": {k: v / n for k, v in line_reasons[f, line].most_common(3) if n and v},
            }
            for (f, line), n in by_line.most_common(top)
        ],
    }


def main(argv=None) -> None:
    from rfworld.datasets.atomic import atomic_write_json

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("source", help="ncu source page, --csv --print-source cuda,sass (.csv or .xz)")
    p.add_argument("--top", type=int, default=20, help="source lines to list")
    p.add_argument("--out", default=None, help="JSON file to write")
    a = p.parse_args(argv)
    try:
        result = stalls(a.source, a.top)
    except (OSError, ValueError) as e:
        print(f"ncu_stalls: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    print(f"{result['samples']:.0f} samples")
    for name, part in (("reason", "by_reason"), ("file", "by_file")):
        print(f"by {name}: " + ", ".join(f"{k} {v:.1%}" for k, v in result[part].items()))
    for t in result["top_lines"]:
        print(f"{t['share']:6.1%} {t['file']}:{t['line']} {t['text'][:70]}")
    if a.out:
        atomic_write_json(a.out, result)


if __name__ == "__main__":
    main()
