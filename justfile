# Convenience recipes; each only calls documented cargo commands.

# Run the tests (the command CI runs).
test:
    cargo test --workspace --release

# Formatting and lints, as CI checks them.
lint:
    cargo fmt --all -- --check
    cargo clippy --workspace --all-targets --release -- -D warnings

# Every benchmark of BENCHMARKS.md: the solver's hot paths (criterion), the
# work-precision and batch tables, and the sweep throughput and memory.
bench:
    cargo bench -p raceway-core --bench core
    cargo bench -p raceway-core --bench work_precision
    cargo bench -p raceway --bench sweep

# Run a sweep file, e.g. `just run sweeps/paper-speed.toml`.
run SWEEP="":
    cargo run --release -p raceway -- run {{SWEEP}}
