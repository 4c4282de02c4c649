"""Forward error correction for the link's frames (docs/protocol.md, "FEC"): Reed-Solomon
over GF(2^8) (`reedsolo`) and PN9 data whitening. Pure functions, no port.

A codeword is ``whiten(RS(payload + CRC16))``: ``nsym`` parity bytes per 255-byte block
correct up to ``nsym // 2`` damaged bytes anywhere in the block. Whitening (XOR with the PN9
sequence, as the CC1101 radios do) makes 0x00 bytes rare in the codeword, so COBS needs one
code byte for a short frame and a receiver can still read a frame whose COBS code bytes were
hit (`mjnav.link.protocol.decode_frame` tries ``frame[1:]`` as the codeword then).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np


class FecError(Exception):
    """More damaged bytes than the Reed-Solomon code corrects (raised as a ProtocolError by
    `mjnav.link.protocol`)."""


def pn9(n: int) -> bytes:
    """The first ``n`` bytes of the PN9 whitening sequence (x^9 + x^5 + 1, seed 0x1FF, LSB
    first): FF E1 1D 9A ED 85 33 24 ..."""
    state, out = 0x1FF, bytearray()
    for _ in range(n):
        out.append(state & 0xFF)
        for _ in range(8):
            bit = (state ^ (state >> 5)) & 1
            state = (state >> 1) | (bit << 8)
    return bytes(out)


_PN9 = np.frombuffer(pn9(4096), dtype=np.uint8)


def whiten(data: bytes) -> bytes:
    """XOR with PN9; its own inverse."""
    if len(data) > _PN9.size:
        raise ValueError(f"{len(data)} bytes > {_PN9.size}: too long to whiten")
    return (np.frombuffer(data, dtype=np.uint8) ^ _PN9[: len(data)]).tobytes()


@lru_cache(maxsize=8)
def _codec(nsym: int):
    import reedsolo

    return reedsolo.RSCodec(nsym, nsize=255)


def rs_encode(data: bytes, nsym: int) -> bytes:
    """``data`` followed by its parity: ``nsym`` bytes per block of ``255 - nsym``."""
    return bytes(_codec(nsym).encode(data))


def rs_decode(code: bytes, nsym: int) -> tuple[bytes, int]:
    """The data of a codeword and how many bytes were corrected; raises FecError if it cannot
    be corrected (or is no codeword of this code at all)."""
    import reedsolo

    nblocks = -(-len(code) // 255)
    if len(code) - nblocks * nsym < 1 or (len(code) % 255 and len(code) % 255 <= nsym):
        raise FecError(f"{len(code)} bytes cannot hold data and {nsym} parity bytes per block")
    try:
        data, _, errata = _codec(nsym).decode(code)
    except reedsolo.ReedSolomonError as exc:
        raise FecError(f"uncorrectable: {exc}") from None
    except (ValueError, IndexError, ZeroDivisionError) as exc:  # malformed input deep inside
        raise FecError(f"uncorrectable: {type(exc).__name__}") from None
    return bytes(data), len(errata)
