#!/usr/bin/env python3
"""Rewrite a raceway results folder the way analysts' tools do.

Usage: rewrite.py WRITER SRC_DIR DST_DIR

Copies SRC_DIR to DST_DIR and rewrites every top-level *.parquet in it with
WRITER, one of:

  pyarrow-<codec>  pyarrow.parquet.write_table with compression <codec>
                   (snappy, gzip, lz4, brotli, zstd, none), the columns in
                   reverse order, row groups of 3 rows, dictionary encoding
  polars           polars.read_parquet(...).write_parquet(...) (its own
                   string types and defaults)
  pandas           pandas.read_parquet(...).to_parquet(...) (snappy, pandas
                   metadata, pandas' string dtype)
  duckdb           COPY (SELECT * FROM file) TO file (FORMAT parquet)

.ci/client-check then reads each copy with `raceway diff`, `plot`, `report`
and `merge`: what those libraries write must read as what raceway wrote.
"""

import shutil
import sys
from pathlib import Path

CODECS = ["snappy", "gzip", "lz4", "brotli", "zstd", "none"]
WRITERS = [f"pyarrow-{c}" for c in CODECS] + ["polars", "pandas", "duckdb"]


def rewrite(writer, path):
    tmp = path.with_suffix(".rewritten")
    if writer.startswith("pyarrow-"):
        import pyarrow.parquet as pq

        table = pq.read_table(path)
        table = table.select(list(reversed(table.column_names)))
        pq.write_table(table, tmp, compression=writer.removeprefix("pyarrow-"),
                       row_group_size=3, use_dictionary=True)
    elif writer == "polars":
        import polars as pl

        pl.read_parquet(path).write_parquet(tmp)
    elif writer == "pandas":
        import pandas as pd

        pd.read_parquet(path).to_parquet(tmp)
    elif writer == "duckdb":
        import duckdb

        duckdb.sql(f"COPY (SELECT * FROM read_parquet('{path}')) TO '{tmp}' (FORMAT parquet)")
    else:
        raise SystemExit(f"unknown writer {writer!r}: one of {', '.join(WRITERS)}")
    tmp.replace(path)


def main(argv):
    if len(argv) != 4:
        raise SystemExit(__doc__)
    writer, src, dst = argv[1], Path(argv[2]), Path(argv[3])
    if writer not in WRITERS:
        raise SystemExit(f"unknown writer {writer!r}: one of {', '.join(WRITERS)}")
    shutil.copytree(src, dst)
    files = sorted(dst.glob("*.parquet"))
    if not files:
        raise SystemExit(f"{src} has no Parquet files")
    for f in files:
        rewrite(writer, f)
    print(f"rewrote {len(files)} files of {dst} with {writer}")


if __name__ == "__main__":
    main(sys.argv)
