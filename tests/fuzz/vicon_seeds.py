#!/usr/bin/env python3
"""Writes the seed corpus of tests/fuzz/vicon_fuzz.cc into the directory given.

Datagrams are packed with struct's '<' (little-endian, no alignment) at the offsets of
mocap-udp.md section 1.2; each seed is byte 0 (mode: tracked name and sequencer config) followed
by chunks of uint16 LE length + datagram, the input format vicon_fuzz.cc reads.
"""
import math
import os
import struct
import sys


def item(name, trans_mm=(0.0, 0.0, 0.0), rot=(0.0, 0.0, 0.0), item_id=0, size=72):
    payload = name.encode().ljust(24, b"\0")[:24] + struct.pack("<6d", *trans_mm, *rot)
    payload = payload.ljust(size, b"\0")[:size]
    return struct.pack("<BH", item_id, size) + payload


def datagram(frame, items, block=256, count=None):
    body = struct.pack("<IB", frame & 0xFFFFFFFF, len(items) if count is None else count)
    body += b"".join(items)
    return body.ljust(block, b"\0") if block else body


def seed(mode, *datagrams):
    out = bytes([mode])
    for d in datagrams:
        out += struct.pack("<H", len(d)) + d
    return out


def main():
    out_dir = sys.argv[1]
    os.makedirs(out_dir, exist_ok=True)
    cf1 = item("cf1", (1000.0, -2000.0, 500.0), (0.1, -0.2, 0.3))
    cf2 = item("cf2", (5.0, 6.0, 7.0), (0.0, math.pi / 2, 1.0))
    wand = item("wand", (-1.0, 0.0, 1.0), (3.0, 0.0, -3.0))
    seeds = {
        "one_object": seed(0, datagram(1, [cf1])),
        "sequence": seed(0, *[datagram(f, [cf1, wand]) for f in (1, 2, 2, 1, 5, 4, 6)]),
        "occluded_split": seed(0, datagram(7, [wand]), datagram(7, [cf1]), datagram(8, [cf2])),
        "wrap": seed(4, *[datagram(f, [cf1]) for f in (0xFFFFFFFE, 0xFFFFFFFF, 0, 1)]),
        "restart": seed(4, datagram(5000, [cf1]), datagram(0, [cf1]), datagram(1, [cf1])),
        "full_1024": seed(1, datagram(9, [item("o%d" % k, (k, k, k)) for k in range(12)] + [cf2],
                                      block=1024)),
        "odd_items": seed(2, datagram(3, [item("x", item_id=1), item("y", size=10),
                                          item("wand", (1.0, 2.0, 3.0), size=80), cf1])),
        "malformed": seed(0, datagram(1, [cf1])[:40], datagram(2, [cf1], count=5),
                          datagram(3, [item("cf1", (float("nan"), 0.0, 0.0))]),
                          datagram(4, [cf1], block=1050), b"\x01\x02", datagram(5, [cf1])),
        "long_name": seed(3, datagram(1, [item("abcdefghijklmnopqrstuvwx", (1.0, 1.0, 1.0))]),
                          datagram(2, [item("abcdefghijklmnopqrstuvwx"), cf1])),
    }
    for name, data in seeds.items():
        with open(os.path.join(out_dir, name), "wb") as f:
            f.write(data)


if __name__ == "__main__":
    main()
