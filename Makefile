# zhskin: the two commands.
#   make demo   install what is missing, build (Release), run the main job on the default character
#   make test   install what is missing, build, run every test through ctest
BUILD ?= build
JOBS ?= $(shell nproc)
ZHSKIN = $(BUILD)/zhskin

.PHONY: all deps configure build test demo bench clean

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

clean:
	rm -rf $(BUILD) $(BUILD).configure.log
