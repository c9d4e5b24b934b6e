#!/usr/bin/env python3
"""Cuts seed inputs for the fuzz targets out of real zhskin files (fuzz/make_corpus.sh).

  corpus_tool.py character BAKE_OR_MODEL OUT   the embedded runtime character file
  corpus_tool.py body FILE OUT                 a checksummed file without its 12-byte header
                                               and 8-byte checksum (fuzz_*_body seeds)
"""
import struct
import sys


class Cursor:
    def __init__(self, b, pos):
        self.b, self.pos = b, pos

    def u64(self):
        v = struct.unpack_from("<Q", self.b, self.pos)[0]
        self.pos += 8
        return v

    def skip(self, n):
        self.pos += n

    def string(self):
        self.skip(self.u64())

    def array(self, elem):
        self.skip(self.u64() * elem)


def character_end(b, start):
    """Byte after the runtime character that starts at `start` (docs/formats.md)."""
    c = Cursor(b, start + 12)
    c.string()                      # name
    for _ in range(3):
        c.array(12)                 # positions, normals, tangents
    c.array(4)                      # triangles
    for _ in range(c.u64()):        # joints
        c.string()
        c.skip(4 + 80)
    c.skip(c.u64() * (4 + 128))     # bones
    for _ in range(3):
        c.array(4)                  # weight offsets, bones, values
    for _ in range(c.u64()):        # clips
        c.string()
        c.skip(16)
        for _ in range(c.u64()):    # tracks
            c.skip(4)
            n = c.u64(); c.skip(n * 8 + n * 24)
            n = c.u64(); c.skip(n * 8 + n * 32)
            n = c.u64(); c.skip(n * 8 + n * 24)
    c.skip(128)                     # root transform
    return c.pos


def main():
    mode, src, out = sys.argv[1:4]
    b = open(src, "rb").read()
    if mode == "character":
        start = b.index(b"ZHSKCHAR")
        piece = b[start:character_end(b, start)]
    elif mode == "body":
        piece = b[12:-8]
    else:
        sys.exit("unknown mode " + mode)
    open(out, "wb").write(piece)


if __name__ == "__main__":
    main()
