"""64 default cases three ways, in one run: ``raceway.simulate`` of a table,
64 subprocess calls of ``raceway run`` (one case each), and one
``raceway run`` of the 64-case sweep. Prints a Markdown table of the wall
time and the time per case (BENCHMARKS.md).

The cases: every key at its default but ``speed_rpm``, 64 values from 600
to 1230 rpm (so that the cases differ). Usage:

    python crates/raceway-py/bench/simulate_vs_cli.py [--threads N] [--rounds 3] [--bin target/release/raceway]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

import raceway

CASES = 64
SPEEDS = [600.0 + 10.0 * i for i in range(CASES)]


def simulate(threads: int) -> tuple[float, pa.Table]:
    t0 = time.perf_counter()
    table = raceway.simulate(pa.table({"speed_rpm": SPEEDS}), threads=threads)
    s = time.perf_counter() - t0
    assert table.num_rows == CASES and table.column("status").to_pylist() == ["ok"] * CASES
    return s, table


def calls(bin: str, tmp: Path, threads: int) -> float:
    for i, speed in enumerate(SPEEDS):
        (tmp / f"one-{i}.toml").write_text(f'name = "one-{i}"\n[model]\nspeed_rpm = {speed!r}\n')
    t0 = time.perf_counter()
    for i in range(CASES):
        subprocess.run(
            [bin, "run", f"one-{i}.toml", "--out", f"one-{i}", "--threads", str(threads), "--force"],
            cwd=tmp, check=True, capture_output=True,
        )
    return time.perf_counter() - t0


def sweep(bin: str, tmp: Path, threads: int) -> float:
    grid = ", ".join(repr(s) for s in SPEEDS)
    (tmp / "all.toml").write_text(f'name = "all"\n[grid]\nspeed_rpm = [{grid}]\n')
    t0 = time.perf_counter()
    subprocess.run([bin, "run", "all.toml", "--out", "all", "--threads", str(threads), "--force"],
                   cwd=tmp, check=True, capture_output=True)
    return time.perf_counter() - t0


def main() -> None:
    repo = Path(__file__).resolve().parents[3]
    parser = argparse.ArgumentParser()
    parser.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--bin", default=os.environ.get("RACEWAY_BIN", str(repo / "target/release/raceway")))
    parser.add_argument("--rounds", type=int, default=3,
                        help="rounds of the three, each round in a rotated order (medians reported)")
    args = parser.parse_args()
    args.bin = os.path.abspath(args.bin)
    tmp = Path(tempfile.mkdtemp(prefix="raceway-bench-"))

    names = [
        "`raceway.simulate` of a 64-row table",
        "64 calls of `raceway run` (one case each)",
        "one `raceway run` of the 64-case sweep",
    ]
    times: list[list[float]] = [[], [], []]
    table = None
    for r in range(args.rounds):
        for k in [(r + j) % 3 for j in range(3)]:
            if k == 0:
                s, table = simulate(args.threads)
            elif k == 1:
                s = calls(args.bin, tmp, args.threads)
            else:
                s = sweep(args.bin, tmp, args.threads)
            times[k].append(s)
    assert table is not None

    # The same numbers both ways (timings aside).
    swept = pq.read_table(tmp / "all" / "cases.parquet").drop_columns(["wall_s"])
    assert table.drop_columns(["wall_s"]).equals(swept), "simulate differs from the sweep"

    cpu_s = sum(table.column("wall_s").to_pylist())
    print(f"{CASES} default cases (speed_rpm 600..1230), {args.threads} threads, "
          f"{args.rounds} rounds in rotated order; the cases' own time in the last simulate "
          f"(sum of wall_s): {cpu_s:.2f} s, {1e3 * cpu_s / CASES:.1f} ms a case\n")
    medians = [statistics.median(t) for t in times]
    print("| how | median wall, s | per case, ms | ratio to the sweep | every round, s |")
    print("|---|---:|---:|---:|---|")
    for name, m, t in zip(names, medians, times):
        print(f"| {name} | {m:.2f} | {1e3 * m / CASES:.1f} | {m / medians[2]:.2f} | "
              f"{', '.join(f'{x:.2f}' for x in t)} |")


if __name__ == "__main__":
    main()
