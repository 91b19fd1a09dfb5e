# The project's commands. `make test` is what CI runs (.ci/run); the README lists both.
.PHONY: demo test rust-test lean-test python-test bench fuzz

PYTHON ?= python3

# Installs the Python package (building the Rust core) and runs the demo scene.
demo:
	$(PYTHON) -m pip install . && $(PYTHON) -m mote demo

# Every test, Rust and Python.
test: rust-test python-test

rust-test:
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets --release -- -D warnings
	cargo test --workspace --release --exclude mote-py
	RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --release
	$(MAKE) lean-test

# The explicit-only engine (no parry, no faer): built, linted and tested on its own.
lean-test:
	cargo clippy --workspace --exclude mote-py --all-targets --release --no-default-features -- -D warnings
	cargo test --workspace --exclude mote-py --release --no-default-features --lib --tests

# Installs the package as a user would (pip install .) and runs its tests against it.
python-test:
	$(PYTHON) -m pip install --quiet ".[test]"
	cd python/tests && $(PYTHON) -m pytest -q

bench:
	cargo bench --bench cloth --bench collisions --bench explicit

# The long property-test campaign: 1e5 random cases per property (`make test` runs 64 of each
# in tests/properties.rs and 30 call sequences in python/tests/test_properties.py).
fuzz:
	MOTE_FUZZ_CASES=100000 cargo test --release --test properties
	MOTE_FUZZ_CASES=100000 cargo test --release --test scene_files damaged
	$(PYTHON) -m pip install --quiet ".[test]"
	cd python/tests && MOTE_FUZZ_CASES=100000 $(PYTHON) -m pytest -q test_properties.py
