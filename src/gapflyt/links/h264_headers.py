"""Just enough of H.264's headers to see a lost picture: ``frame_num`` continuity (ITU-T H.264, 7.3 and 8.2.5.2).

A raw H.264 stream over UDP (a Tello's) has no sequence numbers. When every
datagram of a picture is lost, or its first one (the rest then reads as the
tail of the previous picture), the decoder sees nothing wrong: it decodes the
next pictures against the wrong reference and reports no error. The stream
tells all the same: each reference picture's ``frame_num`` is the previous
one's plus one (modulo ``MaxFrameNum``), unless the SPS allows gaps; a jump
is a lost picture. :class:`FrameNumWatch` reads the SPS for the width of
``frame_num`` and each picture's first slice header for its value.
"""

from __future__ import annotations

__all__ = ["FrameNumWatch", "nal_units"]

#: The Annex B start code prefix.
START_CODE = b"\x00\x00\x01"
#: Bytes of a NAL unit read: its headers come first (an SPS with scaling lists is the longest, well below this).
HEADER_BYTES = 256
#: NAL unit types (Table 7-1).
NAL_SLICE, NAL_IDR_SLICE, NAL_SPS = 1, 5, 7
#: profile_idc values whose SPS carries chroma format, bit depths and scaling matrices (7.3.2.1.1).
HIGH_PROFILES = frozenset((100, 110, 122, 244, 44, 83, 86, 118, 128, 138, 139, 134, 135))


def nal_units(data: bytes) -> list[bytes]:
    """The NAL units (header byte first, start codes removed) of an Annex B byte string."""
    starts = []
    at = data.find(START_CODE)
    while at >= 0:
        starts.append(at + len(START_CODE))
        at = data.find(START_CODE, at + len(START_CODE))
    # A unit ends where the next start code begins (its leading zero of a four-byte start code stripped).
    ends = [s - len(START_CODE) for s in starts[1:]] + [len(data)]
    units = [data[a:b].rstrip(b"\x00") if b < len(data) else data[a:b] for a, b in zip(starts, ends)]
    return [u for u in units if u]


class _Bits:
    """An RBSP bit reader (emulation prevention bytes removed) with Exp-Golomb codes."""

    def __init__(self, nal: bytes):
        self.data = nal[:HEADER_BYTES].replace(b"\x00\x00\x03", b"\x00\x00")
        self.pos = 8  # after the NAL header byte

    def bit(self) -> int:
        byte = self.data[self.pos >> 3]  # IndexError at the end: the caller's sign of a truncated header
        self.pos += 1
        return (byte >> (7 - ((self.pos - 1) & 7))) & 1

    def bits(self, n: int) -> int:
        value = 0
        for _ in range(n):
            value = (value << 1) | self.bit()
        return value

    def ue(self) -> int:
        zeros = 0
        while self.bit() == 0:
            zeros += 1
            if zeros > 31:
                raise ValueError("bad Exp-Golomb code")
        return (1 << zeros) - 1 + self.bits(zeros)

    def se(self) -> int:
        k = self.ue()
        return (k + 1) // 2 if k % 2 else -(k // 2)


def _skip_scaling_list(bits: _Bits, size: int) -> None:
    last = next_scale = 8
    for _ in range(size):
        if next_scale != 0:
            next_scale = (last + bits.se()) % 256
        last = next_scale if next_scale != 0 else last


def _sps_frame_num(nal: bytes) -> tuple[int, int, bool, bool]:
    """(sps id, log2 of MaxFrameNum, separate colour planes, gaps in frame_num allowed) of an SPS NAL unit."""
    bits = _Bits(nal)
    profile = bits.bits(8)
    bits.bits(16)  # constraint flags, level
    sps_id = bits.ue()
    separate_planes = False
    if profile in HIGH_PROFILES:
        chroma = bits.ue()
        if chroma == 3:
            separate_planes = bool(bits.bit())
        bits.ue()
        bits.ue()
        bits.bit()
        if bits.bit():
            for i in range(8 if chroma != 3 else 12):
                if bits.bit():
                    _skip_scaling_list(bits, 16 if i < 6 else 64)
    log2_max_frame_num = bits.ue() + 4
    poc_type = bits.ue()
    if poc_type == 0:
        bits.ue()
    elif poc_type == 1:
        bits.bit()
        bits.se()
        bits.se()
        for _ in range(bits.ue()):
            bits.se()
    bits.ue()  # max_num_ref_frames
    gaps_allowed = bool(bits.bit())
    return sps_id, log2_max_frame_num, separate_planes, gaps_allowed


class FrameNumWatch:
    """Follows ``frame_num`` over a stream's pictures and says when one is missing (see the module notes)."""

    def __init__(self):
        self._sps: dict[int, tuple[int, bool, bool]] = {}
        self._last_ref: int | None = None

    def restart(self) -> None:
        """Forget the last picture (the caller drops until a key frame anyway)."""
        self._last_ref = None

    def picture_follows(self, access_unit: bytes) -> bool:
        """Read one access unit; False when a picture before it is missing (or its headers do not parse)."""
        try:
            return self._read(access_unit)
        except (IndexError, ValueError):
            self._last_ref = None
            return False

    def _read(self, access_unit: bytes) -> bool:
        for nal in nal_units(access_unit):
            kind, ref_idc = nal[0] & 0x1F, (nal[0] >> 5) & 3
            if kind == NAL_SPS:
                sps_id, log2_max, planes, gaps = _sps_frame_num(nal)
                self._sps = {sps_id: (log2_max, planes, gaps)}
                continue
            if kind not in (NAL_SLICE, NAL_IDR_SLICE):
                continue
            if not self._sps:
                return False  # no SPS seen yet: nothing decodes before the next key frame anyway
            log2_max, planes, gaps = next(iter(self._sps.values()))
            bits = _Bits(nal)
            bits.ue()  # first_mb_in_slice
            bits.ue()  # slice_type
            bits.ue()  # pic_parameter_set_id
            if planes:
                bits.bits(2)
            frame_num = bits.bits(log2_max)
            follows = kind == NAL_IDR_SLICE or gaps or self._last_ref is None or \
                frame_num in (self._last_ref, (self._last_ref + 1) % (1 << log2_max))
            if kind == NAL_IDR_SLICE or ref_idc:
                self._last_ref = frame_num
            return follows and (self._last_ref is not None)
        return True  # no picture in it (parameter sets, delimiters)
