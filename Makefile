# The two commands a user needs on a fresh Debian 12 machine:
#   make demo   build (Release) and run the built-in demonstration
#   make test   build with sanitizers and run the whole test suite
# (`make lint` runs clang-tidy over the sources of that build; CI runs it after `make test`.)
# Both install missing dependencies first (scripts/install-deps.sh).

DEMO_OUT ?= build/demo-workspace

.PHONY: deps demo test lint bench dev clean

deps:
	scripts/install-deps.sh

demo: deps
	cmake --preset release
	cmake --build --preset release
	build/release/traverse demo --out $(DEMO_OUT)

test: deps
	cmake --preset test
	cmake --build --preset test
	ctest --preset test

lint: test
	ctest --preset lint

# Google Benchmarks, Release build; prints medians of repeated runs.
bench: deps
	cmake --preset release
	cmake --build --preset release
	@for b in build/release/bench/bench_*; do \
	  echo "== $$b"; $$b --benchmark_repetitions=5 --benchmark_report_aggregates_only=true; \
	done

dev: deps
	cmake --preset dev
	cmake --build --preset dev
	ctest --preset dev

clean:
	rm -rf build
