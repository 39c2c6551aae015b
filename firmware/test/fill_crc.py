"""Fills the '*????' placeholders of vectors.txt with the CRC of each frame (run after editing)."""
import binascii
import pathlib
import re

def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE, as binascii computes it from the initial value 0xFFFF."""
    return binascii.crc_hqx(data, 0xFFFF)

def unescape(s: str) -> bytes:
    return s.encode("latin-1").decode("unicode_escape").encode("latin-1")

path = pathlib.Path(__file__).with_name("vectors.txt")
text = path.read_text()
fill = lambda m: "$%s*%04X" % (m.group(1), crc16(unescape(m.group(1))))
path.write_text(re.sub(r"\$([^$*\n]*)\*\?\?\?\?", fill, text))
