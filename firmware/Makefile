# headmon firmware: host tests, Cortex-M3 builds, size report, QEMU run and benchmark.
# Needs: cargo (stable), `rustup target add thumbv7m-none-eabi`; for `qemu`/`bench`: qemu-system-arm.
# Build products stay in firmware/target (gitignored), so warm runs are incremental.
CARGO   ?= cargo
QEMU    ?= qemu-system-arm
PYTHON  ?= python3
TARGET  := thumbv7m-none-eabi
OUT     := target/$(TARGET)/release
ELF_QEMU  := $(OUT)/qemu
ELF_BENCH := $(OUT)/qemu-bench
ELF_BOARD := $(OUT)/board

.PHONY: all test host-test build build-qemu build-board host-sim size qemu bench fmt clean

all: test size

## test: cargo tests of the protocol and device-logic crates (shared vectors, properties),
##       the host simulator, and both Cortex-M3 builds
test: host-test build

host-test:
	$(CARGO) test -p protocol -p device
	$(CARGO) build --release -p host-sim

build: build-qemu build-board

build-qemu:
	$(CARGO) build --release -p qemu --target $(TARGET)

build-board:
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
