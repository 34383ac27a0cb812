# headmon firmware: host tests, Cortex-M3 builds, size report, QEMU run and benchmark.
# Needs: cargo (stable); the thumbv7m-none-eabi target (added here with rustup when missing);
# for `qemu`/`bench`: qemu-system-arm.
# Build products stay in firmware/target (gitignored), so warm runs are incremental.
CARGO   ?= cargo
RUSTC   ?= rustc
RUSTUP  ?= rustup
QEMU    ?= qemu-system-arm
PYTHON  ?= python3
TARGET  := thumbv7m-none-eabi
OUT     := target/$(TARGET)/release
ELF_QEMU  := $(OUT)/qemu
ELF_BENCH := $(OUT)/qemu-bench
ELF_BOARD := $(OUT)/board

.PHONY: all test host-test lint lint-target target build build-qemu build-board host-sim size qemu bench fmt clean

# The target's core library is there (rustup's or a distribution's), or rustup adds it. Without
# it the Cortex-M builds fail with "can't find crate for `core`".
HAVE_TARGET := [ -d "$$($(RUSTC) --print target-libdir --target $(TARGET) 2>/dev/null)" ]
ADD_TARGET  := $(HAVE_TARGET) || { command -v $(RUSTUP) >/dev/null 2>&1 && \
               echo "firmware: adding the $(TARGET) target (rustup)" && $(RUSTUP) target add $(TARGET); }

# rustfmt and clippy are rustup components of the toolchain; rustup adds them when missing (a
# distribution's cargo without them cannot lint: said so, and the tests still run).
HAVE_LINT := $(CARGO) fmt --version >/dev/null 2>&1 && $(CARGO) clippy --version >/dev/null 2>&1
ADD_LINT  := $(HAVE_LINT) || { command -v $(RUSTUP) >/dev/null 2>&1 && \
             echo "firmware: adding the rustfmt and clippy components (rustup)" && \
             $(RUSTUP) component add rustfmt clippy && $(HAVE_LINT); }
CLIPPY_HOST := $(CARGO) clippy -p protocol -p device -p host-sim --all-targets -- -D warnings

all: test size

## test: lint (rustfmt, clippy), cargo tests of the protocol and device-logic crates (shared
##       vectors, properties), the host simulator, and both Cortex-M3 builds and their clippy
##       (skipped, saying so, when the target is missing and rustup cannot add it)
test: lint host-test
	@if $(ADD_TARGET); then $(MAKE) --no-print-directory build lint-target; \
	else echo "firmware: Cortex-M3 builds skipped: no $(TARGET) target, and no rustup to add it or it failed (host crates tested)"; fi

## lint: `cargo fmt --check` over the workspace and clippy with warnings as errors on the host
##       crates (`make fmt` rewrites the formatting)
lint:
	@if $(ADD_LINT); then \
	  echo "$(CARGO) fmt --all --check" && $(CARGO) fmt --all --check && \
	  echo "$(CLIPPY_HOST)" && $(CLIPPY_HOST); \
	else echo "firmware: lint skipped: no rustfmt/clippy, and no rustup to add them or it failed"; fi

## lint-target: clippy with warnings as errors on the Cortex-M3 crates (qemu, board)
lint-target: target
	@if $(HAVE_LINT); then \
	  echo "$(CARGO) clippy --release --target $(TARGET) -p qemu -p board -- -D warnings" && \
	  $(CARGO) clippy --release --target $(TARGET) -p qemu -p board -- -D warnings; \
	else echo "firmware: Cortex-M3 lint skipped: no clippy"; fi

host-test:
	$(CARGO) test -p protocol -p device
	$(CARGO) build --release -p host-sim

## target: the Cortex-M3 target, added with rustup when it is missing
target:
	@$(ADD_TARGET) || { echo "firmware: no $(TARGET) target: install it (rustup target add $(TARGET))" >&2; exit 1; }

build: build-qemu build-board

build-qemu: target
	$(CARGO) build --release -p qemu --target $(TARGET)

build-board: target
	$(CARGO) build --release -p board --target $(TARGET)

host-sim:
	$(CARGO) build --release -p host-sim

## size: flash / RAM of each firmware against its chip (STM32F103RE 512K/64K; QEMU's F100 128K/8K)
size: build
	$(PYTHON) size.py board=$(ELF_BOARD):512:64 qemu=$(ELF_QEMU):128:8

## qemu: run the QEMU build; USART1 is on the pseudo-terminal QEMU prints
qemu: build-qemu
	$(QEMU) -M stm32vldiscovery -nographic -monitor none -serial pty -kernel $(ELF_QEMU)

## bench: instructions per sample on the Cortex-M3 (QEMU with -icount: virtual time = instructions)
bench: build-qemu
	$(QEMU) -M stm32vldiscovery -nographic -monitor none -semihosting -icount shift=0 -kernel $(ELF_BENCH)

fmt:
	$(CARGO) fmt --all

clean:
	$(CARGO) clean
