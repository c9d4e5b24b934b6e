# zhskin: the two commands.
#   make demo   install what is missing, build (Release), run the main job on the default character
#   make test   install what is missing, build, run every test through ctest
# Robustness (docs/robustness.md):
#   make test-asan  the whole suite built with ASan + UBSan (-O1 -g) in build-asan
#   make fuzz       the libFuzzer targets of fuzz/ (clang, build-fuzz), FUZZ_SECONDS each
#   make fuzz-replay  the same targets replay their seeds and every kept finding once (CI)
BUILD ?= build
JOBS ?= $(shell nproc)
ZHSKIN = $(BUILD)/zhskin

ASAN_BUILD = build-asan
FUZZ_BUILD = build-fuzz
FUZZ_SECONDS ?= 60

.PHONY: all deps configure build test demo bench clean test-asan fuzz fuzz-replay

all: build

deps:
	@scripts/install-deps

configure: deps
	@cmake -S . -B $(BUILD) -G Ninja -DCMAKE_BUILD_TYPE=Release > $(BUILD).configure.log 2>&1 || (cat $(BUILD).configure.log; exit 1)

build: configure
	@cmake --build $(BUILD) -j $(JOBS)

test: build
	cd $(BUILD) && ctest --output-on-failure -j $(JOBS)

# The demo needs only the command-line tool: build that target alone (tests come with `make test`).
demo: configure
	@cmake --build $(BUILD) -j $(JOBS) --target zhskin
	$(ZHSKIN) demo --out out/demo

bench: build
	$(BUILD)/bench/zhskin_microbench --benchmark_min_time=0.2

# consumer_find_package is left out: a consumer would need the sanitizer runtime too.
test-asan: deps
	@cmake --preset asan > $(ASAN_BUILD).configure.log 2>&1 || (cat $(ASAN_BUILD).configure.log; exit 1)
	@cmake --build $(ASAN_BUILD) -j $(JOBS)
	cd $(ASAN_BUILD) && ASAN_OPTIONS=detect_leaks=1:abort_on_error=1:suppressions=$(CURDIR)/fuzz/asan.supp \
	  LSAN_OPTIONS=suppressions=$(CURDIR)/fuzz/lsan.supp UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
	  ctest --output-on-failure -j $(JOBS) -E consumer_find_package

fuzz: build
	@cmake --preset fuzz > $(FUZZ_BUILD).configure.log 2>&1 || (cat $(FUZZ_BUILD).configure.log; exit 1)
	@cmake --build $(FUZZ_BUILD) -j $(JOBS) --target fuzz_targets
	fuzz/run_fuzzers.sh $(ZHSKIN) $(FUZZ_BUILD) $(FUZZ_SECONDS)

fuzz-replay: build
	@cmake --preset fuzz > $(FUZZ_BUILD).configure.log 2>&1 || (cat $(FUZZ_BUILD).configure.log; exit 1)
	@cmake --build $(FUZZ_BUILD) -j $(JOBS) --target fuzz_targets
	fuzz/run_fuzzers.sh $(ZHSKIN) $(FUZZ_BUILD) 0

clean:
	rm -rf $(BUILD) $(BUILD).configure.log $(ASAN_BUILD) $(ASAN_BUILD).configure.log $(FUZZ_BUILD) $(FUZZ_BUILD).configure.log
