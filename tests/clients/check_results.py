#!/usr/bin/env python3
"""Open a raceway results folder with real clients: pyarrow, polars, DuckDB.

Usage: check_results.py RESULTS_DIR

Checks, with each client: the row count (summary.json's case total), the
column names (every sweep key, every feature named in summary.json, the
solver statistics), the dtypes (numbers are float64/int64, words are
strings: no object columns of numbers), the units in the Arrow field
metadata and the file key-value metadata, and a join of cases with spectra
on case_id. Prints one line per check and a final 'N passed, M failed' line;
exits non-zero if any check failed.
"""

import json
import sys
import traceback
from pathlib import Path

# The parameter keys of a sweep file (sweeps/README.md), with their units.
PARAMETERS = {
    "speed_rpm": "rpm", "load_n": "N", "defect_amplitude_um": "um",
    "defect_arc_deg": "deg", "defect_waves": "1", "defect_center_deg": "deg",
    "defect_profile": None, "defect_location": None, "defect_path": None,
    "radial_clearance_um": "um", "n_balls": "1",
    "ball_diameter_mm": "mm", "pitch_diameter_mm": "mm",
    "contact_angle_deg": "deg", "ball_mass_kg": "kg", "shaft_mass_kg": "kg",
    "rotor_mass_kg": "kg", "unbalance_eccentricity_um": "um",
    "inner_damping_ns_per_m": "N*s/m", "ball_damping_ns_per_m": "N*s/m",
    "groove_curvature_inner": "1", "groove_curvature_outer": "1",
    "youngs_modulus_gpa": "GPa", "poisson_ratio": "1", "balls": None,
    "housing": None, "housing_mass_kg": "kg", "housing_stiffness_n_per_m": "N/m",
    "housing_damping_ns_per_m": "N*s/m", "signal": None, "sensor_resonance_hz": "Hz",
    "sensor_damping_ratio": "1", "sensor_gain": "1",
    "cage_slip_percent": "%", "ball_jitter_percent": "%", "noise_rms_ms2": "m/s^2",
    "signal_seed": "1",
    "method": None, "step_s": "s", "rtol": "1", "settle_s": "s",
    "record_s": "s", "sample_rate_hz": "Hz", "oversample": "1",
}
INTEGER_COLUMNS = {"case_id", "n_balls", "signal_seed", "oversample", "steps", "rejected_steps",
                   "rhs_evals"}
STRING_COLUMNS = {"status", "error", "defect_profile", "defect_location", "defect_path",
                  "balls", "housing", "signal", "method"}
SPECTRA_COLUMNS = {"case_id": "1", "freq_hz": "Hz", "amp_ms2": "m/s^2", "env_amp_ms2sq": "(m/s^2)^2"}

results = []


def check(name):
    def wrap(fn):
        try:
            fn()
            results.append((name, None))
            print(f"PASS {name}")
        except Exception as e:  # noqa: BLE001 - report every failure
            results.append((name, e))
            print(f"FAIL {name}: {e!r}")
            traceback.print_exc(limit=3)
        return fn
    return wrap


def main(argv):
    if len(argv) != 2:
        print(__doc__)
        return 2
    d = Path(argv[1])
    summary = json.loads((d / "summary.json").read_text())
    total = summary["cases"]["total"]
    failed = summary["cases"]["failed"]
    features = {f["name"]: f for f in summary["features"]}  # in column order
    expected = ["case_id", "status", "error", *PARAMETERS, *features,
                "steps", "rejected_steps", "rhs_evals", "wall_s"]
    cases_path = str(d / "cases.parquet")
    spectra_path = str(d / "spectra.parquet")

    import duckdb
    import polars as pl
    import pyarrow as pa
    import pyarrow.parquet as pq

    def expected_unit(col):
        if col in PARAMETERS:
            return PARAMETERS[col]
        if col in features:
            return features[col]["unit"]
        return {"case_id": "1", "steps": "1", "rejected_steps": "1",
                "rhs_evals": "1", "wall_s": "s"}.get(col)

    # ---------------------------------------------------------------- pyarrow
    @check("pyarrow: cases row count, column names and order by case_id")
    def _():
        t = pq.read_table(cases_path)
        assert t.num_rows == total, (t.num_rows, total)
        assert t.column_names == expected, set(t.column_names) ^ set(expected)
        assert t.column("case_id").to_pylist() == list(range(total))
        status = t.column("status").to_pylist()
        assert status.count("failed") == failed, status
        errors = t.column("error").to_pylist()
        assert all((e is None) == (s == "ok") for e, s in zip(errors, status))

    @check("pyarrow: cases dtypes (float64/int64 numbers, string words)")
    def _():
        schema = pq.read_schema(cases_path)
        for field in schema:
            if field.name in STRING_COLUMNS:
                assert pa.types.is_string(field.type), (field.name, field.type)
            elif field.name in INTEGER_COLUMNS:
                assert field.type == pa.int64(), (field.name, field.type)
            else:
                assert field.type == pa.float64(), (field.name, field.type)

    @check("pyarrow: unit of every numeric column in the field metadata")
    def _():
        schema = pq.read_schema(cases_path)
        for field in schema:
            unit = (field.metadata or {}).get(b"unit")
            want = expected_unit(field.name)
            if want is None:
                assert unit is None, (field.name, unit)
            else:
                assert unit is not None and unit.decode() == want, (field.name, unit, want)
        spectra = pq.read_schema(spectra_path)
        for name, unit in SPECTRA_COLUMNS.items():
            assert spectra.field(name).metadata[b"unit"].decode() == unit, name

    @check("pyarrow: file key-value metadata (sweep name, hash, version)")
    def _():
        for path, table in [(cases_path, "cases"), (spectra_path, "spectra")]:
            kv = {k.decode(): v.decode() for k, v in pq.read_metadata(path).metadata.items()}
            assert kv["raceway.table"] == table, kv
            assert kv["raceway.sweep_name"] == summary["name"], kv
            assert kv["raceway.sweep_sha256"] == summary["sweep_sha256"], kv
            assert kv["raceway.version"] == summary["raceway_version"], kv
            assert kv["raceway.git_commit"] == summary["git_commit"], kv

    @check("pyarrow: spectra columns, dtypes, ok cases only, up to spectra_max_hz")
    def _():
        t = pq.read_table(spectra_path)
        assert t.column_names == list(SPECTRA_COLUMNS), t.column_names
        for name in SPECTRA_COLUMNS:
            want = pa.int64() if name == "case_id" else pa.float64()
            assert t.schema.field(name).type == want, name
        ok_ids = {r["case_id"] for r in pq.read_table(cases_path).to_pylist() if r["status"] == "ok"}
        assert set(t.column("case_id").to_pylist()) == ok_ids
        max_hz = summary["output"]["spectra_max_hz"]
        if max_hz is not None:
            assert max(t.column("freq_hz").to_pylist()) <= max_hz + 1e-9

    # ----------------------------------------------------------------- polars
    @check("polars: cases shape, names and dtypes (no Object columns)")
    def _():
        df = pl.read_parquet(cases_path)
        assert df.height == total, df.height
        assert df.columns == expected
        for name, dtype in df.schema.items():
            assert dtype != pl.Object, name
            if name in STRING_COLUMNS:
                assert dtype == pl.String, (name, dtype)
            elif name in INTEGER_COLUMNS:
                assert dtype == pl.Int64, (name, dtype)
            else:
                assert dtype == pl.Float64, (name, dtype)
        assert df["case_id"].to_list() == list(range(total))
        assert df.filter(pl.col("status") == "failed").height == failed
        # Failed cases have null features, ok cases have values.
        ok = df.filter(pl.col("status") == "ok")
        assert ok["rms_ms2"].null_count() == 0
        assert df.filter(pl.col("status") == "failed")["rms_ms2"].null_count() == failed

    @check("polars: join of cases with spectra on case_id")
    def _():
        cases = pl.read_parquet(cases_path)
        spectra = pl.read_parquet(spectra_path)
        assert spectra.schema["freq_hz"] == pl.Float64
        joined = spectra.join(cases, on="case_id", how="inner")
        assert joined.height == spectra.height, (joined.height, spectra.height)
        assert (joined["status"] == "ok").all()
        per_case = joined.group_by("case_id").agg(pl.len().alias("bins"))
        assert per_case["bins"].n_unique() == 1, per_case  # same bins in every case
        # The analyst's plot of one case: speed and its spectrum.
        first = joined.filter(pl.col("case_id") == joined["case_id"].min()).sort("freq_hz")
        assert first["freq_hz"][0] == 0.0 and first["speed_rpm"].n_unique() == 1

    # ----------------------------------------------------------------- duckdb
    @check("duckdb: row count, column types, key-value metadata")
    def _():
        con = duckdb.connect()
        n = con.execute(f"SELECT count(*) FROM read_parquet('{cases_path}')").fetchone()[0]
        assert n == total, n
        cols = con.execute(f"DESCRIBE SELECT * FROM read_parquet('{cases_path}')").fetchall()
        names = [c[0] for c in cols]
        assert names == expected, set(names) ^ set(expected)
        for name, dtype, *_ in cols:
            if name in STRING_COLUMNS:
                assert dtype == "VARCHAR", (name, dtype)
            elif name in INTEGER_COLUMNS:
                assert dtype == "BIGINT", (name, dtype)
            else:
                assert dtype == "DOUBLE", (name, dtype)
        kv = dict(
            (k.decode() if isinstance(k, bytes) else k, v.decode() if isinstance(v, bytes) else v)
            for k, v in con.execute(
                f"SELECT key, value FROM parquet_kv_metadata('{cases_path}')"
            ).fetchall()
        )
        assert kv["raceway.sweep_sha256"] == summary["sweep_sha256"], kv

    @check("duckdb: join of cases with spectra on case_id")
    def _():
        con = duckdb.connect()
        rows = con.execute(f"""
            SELECT c.case_id, c.speed_rpm, c.bpfo_hz, count(*) AS bins, max(s.amp_ms2) AS top
            FROM read_parquet('{cases_path}') c
            JOIN read_parquet('{spectra_path}') s USING (case_id)
            GROUP BY ALL ORDER BY c.case_id
        """).fetchall()
        ok = con.execute(
            f"SELECT count(*) FROM read_parquet('{cases_path}') WHERE status = 'ok'"
        ).fetchone()[0]
        assert len(rows) == ok, (len(rows), ok)
        assert all(r[3] == rows[0][3] and r[4] >= 0 for r in rows), rows
        n_spectra = con.execute(f"SELECT count(*) FROM read_parquet('{spectra_path}')").fetchone()[0]
        assert sum(r[3] for r in rows) == n_spectra

    passed = sum(1 for _, e in results if e is None)
    failed_checks = len(results) - passed
    print(f"checked {d} with pyarrow {pa.__version__}, polars {pl.__version__}, duckdb {duckdb.__version__}")
    print(f"client-check: {passed} passed, {failed_checks} failed")
    return 0 if failed_checks == 0 else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
