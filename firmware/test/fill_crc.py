"""Fills the '*????' placeholders of vectors.txt with the CRC of each frame (run after editing)."""
import pathlib
import re

def crc16(data: bytes) -> int:
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else crc << 1
            crc &= 0xFFFF
    return crc

def unescape(s: str) -> bytes:
    return s.encode("latin-1").decode("unicode_escape").encode("latin-1")

path = pathlib.Path(__file__).with_name("vectors.txt")
text = path.read_text()
fill = lambda m: "$%s*%04X" % (m.group(1), crc16(unescape(m.group(1))))
path.write_text(re.sub(r"\$([^$*\n]*)\*\?\?\?\?", fill, text))
