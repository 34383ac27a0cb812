#!/usr/bin/env python3
"""Flash and RAM use of the firmware ELF files, against the chips' limits.

Reads the ELF section headers directly (no binutils needed): flash = every allocated section
with contents (vector table, code, read-only data, the initial values of .data); RAM = .data,
.bss and .uninit; what is left of RAM is the stack. Exit status 1 if a build does not fit.

    python3 size.py NAME=ELF:FLASH_KB:RAM_KB ...
"""
import struct
import sys

SHF_ALLOC = 0x2
SHT_NOBITS = 8


def sections(path):
    with open(path, "rb") as f:
        data = f.read()
    if data[:4] != b"\x7fELF" or data[4] != 1:
        raise SystemExit(f"{path}: not a 32-bit ELF file")
    shoff, = struct.unpack_from("<I", data, 0x20)
    shentsize, shnum, shstrndx = struct.unpack_from("<HHH", data, 0x2E)
    hdrs = [struct.unpack_from("<IIIIIIIIII", data, shoff + i * shentsize) for i in range(shnum)]
    strtab_off = hdrs[shstrndx][4]
    out = []
    for name_off, stype, flags, addr, _off, size, *_ in hdrs:
        end = data.index(b"\0", strtab_off + name_off)
        out.append((data[strtab_off + name_off:end].decode(), stype, flags, addr, size))
    return out


def usage(path):
    flash = ram = 0
    for _name, stype, flags, addr, size in sections(path):
        if not flags & SHF_ALLOC or size == 0:
            continue
        in_ram = 0x20000000 <= addr < 0x40000000
        if stype != SHT_NOBITS:
            flash += size          # .data's initial values live in flash too
        if in_ram:
            ram += size
    return flash, ram


def main(argv):
    ok = True
    print(f"{'build':<8} {'flash used':>12} {'of':>6} {'RAM static':>12} {'of':>6}  stack left")
    for spec in argv:
        name, rest = spec.split("=", 1)
        path, fkb, rkb = rest.rsplit(":", 2)
        flash, ram = usage(path)
        fl, rl = int(fkb) * 1024, int(rkb) * 1024
        fits = flash <= fl and ram < rl
        ok &= fits
        print(f"{name:<8} {flash:>8} B {100 * flash / fl:4.1f}% {fkb:>4}K {ram:>8} B {100 * ram / rl:4.1f}% {rkb:>4}K  "
              f"{rl - ram} B{'' if fits else '  DOES NOT FIT'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
