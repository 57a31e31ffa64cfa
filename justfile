# Convenience recipes; each only calls documented cargo commands.

# Run the tests (the command CI runs).
test:
    cargo test --workspace --release

# Formatting and lints, as CI checks them.
lint:
    cargo fmt --all -- --check
    cargo clippy --workspace --all-targets --release -- -D warnings

# Criterion benchmarks of the solver.
bench:
    cargo bench -p raceway-core

# Run a sweep file, e.g. `just run sweeps/paper-speed.toml`.
run SWEEP="":
    cargo run --release -p raceway -- run {{SWEEP}}
