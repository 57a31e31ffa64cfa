"""64 default cases three ways, in one run: ``raceway.simulate`` of a table,
64 subprocess calls of ``raceway run`` (one case each), and one
``raceway run`` of the 64-case sweep. Prints a Markdown table of the wall
time and the time per case (BENCHMARKS.md).

The cases: every key at its default but ``speed_rpm``, 64 values from 600
to 1230 rpm (so that the cases differ). Usage:

    python crates/raceway-py/bench/simulate_vs_cli.py [--threads N] [--bin target/release/raceway]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import tempfile
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

import raceway

CASES = 64
SPEEDS = [600.0 + 10.0 * i for i in range(CASES)]


def main() -> None:
    repo = Path(__file__).resolve().parents[3]
    parser = argparse.ArgumentParser()
    parser.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--bin", default=os.environ.get("RACEWAY_BIN", str(repo / "target/release/raceway")))
    args = parser.parse_args()
    args.bin = os.path.abspath(args.bin)
    tmp = Path(tempfile.mkdtemp(prefix="raceway-bench-"))

    t0 = time.perf_counter()
    table = raceway.simulate(pa.table({"speed_rpm": SPEEDS}), threads=args.threads)
    simulate_s = time.perf_counter() - t0
    assert table.num_rows == CASES and table.column("status").to_pylist() == ["ok"] * CASES

    t0 = time.perf_counter()
    for i, speed in enumerate(SPEEDS):
        (tmp / f"one-{i}.toml").write_text(f'name = "one-{i}"\n[model]\nspeed_rpm = {speed!r}\n')
        subprocess.run(
            [args.bin, "run", f"one-{i}.toml", "--out", f"one-{i}", "--threads", str(args.threads)],
            cwd=tmp, check=True, capture_output=True,
        )
    calls_s = time.perf_counter() - t0

    grid = ", ".join(repr(s) for s in SPEEDS)
    (tmp / "all.toml").write_text(f'name = "all"\n[grid]\nspeed_rpm = [{grid}]\n')
    t0 = time.perf_counter()
    subprocess.run([args.bin, "run", "all.toml", "--out", "all", "--threads", str(args.threads)],
                   cwd=tmp, check=True, capture_output=True)
    sweep_s = time.perf_counter() - t0

    # The same numbers all three ways (timings aside).
    swept = pq.read_table(tmp / "all" / "cases.parquet").drop_columns(["wall_s"])
    assert table.drop_columns(["wall_s"]).equals(swept), "simulate differs from the sweep"

    cpu_s = sum(table.column("wall_s").to_pylist())
    print(f"{CASES} default cases (speed_rpm 600..1230), {args.threads} threads; "
          f"the cases' own time (sum of wall_s): {cpu_s:.2f} s, {1e3 * cpu_s / CASES:.1f} ms a case\n")
    print("| how | wall, s | per case, ms |")
    print("|---|---:|---:|")
    for name, s in [
        ("`raceway.simulate` of a 64-row table", simulate_s),
        ("64 calls of `raceway run` (one case each)", calls_s),
        ("one `raceway run` of the 64-case sweep", sweep_s),
    ]:
        print(f"| {name} | {s:.2f} | {1e3 * s / CASES:.1f} |")


if __name__ == "__main__":
    main()
