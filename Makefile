# ehc — the two commands of the README, and a few more.
#   make run    install what is missing, then run the default simulated scenario (writes out/)
#   make test   install what is missing, then run the whole test suite
.PHONY: run test setup bench fmt

run: setup
	cargo run --release --locked -- sim

test: setup
	cargo test --workspace --locked --no-fail-fast

setup:
	@scripts/setup.sh

bench: setup
	cargo run --release --locked -- sim --bench

fmt:
	cargo fmt --all
