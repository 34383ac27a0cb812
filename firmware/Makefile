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

.PHONY: all test host-test target build build-qemu build-board host-sim size qemu bench fmt clean

# The target's core library is there (rustup's or a distribution's), or rustup adds it. Without
# it the Cortex-M builds fail with "can't find crate for `core`".
HAVE_TARGET := [ -d "$$($(RUSTC) --print target-libdir --target $(TARGET) 2>/dev/null)" ]
ADD_TARGET  := $(HAVE_TARGET) || { command -v $(RUSTUP) >/dev/null 2>&1 && \
               echo "firmware: adding the $(TARGET) target (rustup)" && $(RUSTUP) target add $(TARGET); }

all: test size

## test: cargo tests of the protocol and device-logic crates (shared vectors, properties),
##       the host simulator, and both Cortex-M3 builds (skipped, saying so, when the target is
##       missing and rustup cannot add it)
test: host-test
	@if $(ADD_TARGET); then $(MAKE) --no-print-directory build; \
	else echo "firmware: Cortex-M3 builds skipped: no $(TARGET) target, and no rustup to add it or it failed (host crates tested)"; fi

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
