//! No code. This crate's Cargo.toml asks for the features the window turns on in crates
//! both builds share, so `cargo build --no-default-features` and `cargo build` compile
//! them once (what cargo-hakari's workspace-hack crates do). `scripts/shared-features.sh`
//! checks that nothing shared differs.
