# sph: the two commands of the quick start are `make run` and `make test`; `make validate` runs
# the validation cases (docs/validation.md).
BUILD ?= build
JOBS ?= 2
SCENE ?= scenes/toy_star_case2.toml
SPH := $(BUILD)/bin/sph

.PHONY: all deps build run test bench validate clean

all: build

deps:
	@bash scripts/install-deps.sh

$(BUILD)/CMakeCache.txt: | deps
	@cmake -S . -B $(BUILD) -DCMAKE_BUILD_TYPE=Release >/dev/null

build: deps $(BUILD)/CMakeCache.txt
	@cmake --build $(BUILD) -j$(JOBS)

run: build
	@$(SPH) run $(SCENE)

test: build
	@cd $(BUILD) && ctest --output-on-failure -j$(JOBS)

validate: build
	@$(SPH) validate

bench: build
	@$(SPH) bench

clean:
	rm -rf $(BUILD)
