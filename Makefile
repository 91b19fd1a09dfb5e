# The project's commands. `make test` is what CI runs (.ci/run).
.PHONY: demo test bench

demo:
	cargo run --release --example hanging_cloth

test:
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets --release -- -D warnings
	cargo test --workspace --release
	RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --release

bench:
	cargo bench --bench cloth
