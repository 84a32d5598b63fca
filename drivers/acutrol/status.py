"""The status words of an ACUTROL controller, decoded into what the engine needs.

ACUTROL3000 (`:Status:CSR? REG`): the system-interlock summary SI has, per axis n (1..6), a hardware
interlock bit at 2n and a software-fault bit at 2n+1; A(n)INTLK and A(n)SWFLT say which; A(n)DYN
has the position-profile-complete bit. ACT2000 (`:Status:ECP n,3`): a mode and a 32-bit status word.
Bit numbers from the ACL programming manual's status appendix and ECP tables.
"""

from __future__ import annotations

SI_AXIS_INTLK = 2  # bit of axis 1; axis n at 2n
DYN_POSITION_PROFILE_COMPLETE = 8
DYN_RATE_PROFILE_COMPLETE = 9

INTLK_BITS = {6: "power amplifier acknowledge", 7: "INTLK1", 8: "INTLK2", 9: "master interlock",
              10: "AIM fault (DMA sync)", 11: "AIM fault (software watchdog)", 12: "AIM fault (clock watchdog)",
              13: "AIM fault (serial data link)", 14: "AIM fault (servo interlock link)",
              15: "AIM fault (10 kHz lock)"}
SWFLT_BITS = {0: "software abort", 1: "rate trip", 2: "position tracking error", 3: "frame time error",
              4: "program error", 5: "miscorrelation", 6: "calibration CRC error", 7: "fine feedback lost",
              8: "coarse feedback lost", 9: "self-test failure"}

ECP_PROFILE_COMPLETE = 7
ECP_PA_ACK = 28
ECP_FAULT_BITS = {8: "watchdog failure", 10: "transducer feedback lost", 14: "rate trip",
                  15: "following error trip", 21: "program error", 23: "track mode time-out",
                  27: "power amplifier fault (interlock open)"}
ECP_MODES = {0: "Position", 1: "Rate", 2: "ARate", 3: "Synthesis", 4: "Track", 5: "Abort"}

STB_SI, STB_ACP, STB_MSS, STB_EQ = 0, 1, 6, 7


def si_axis_bits(si: int, axis: int) -> tuple[bool, bool]:
    """(hardware interlock/fault, software fault) of one axis in the SI summary."""
    return bool(si >> (2 * axis) & 1), bool(si >> (2 * axis + 1) & 1)


def names(word: int, table: dict[int, str]) -> list[str]:
    return [text for bit, text in sorted(table.items()) if word >> bit & 1] + [
        f"bit {b}" for b in range(32) if word >> b & 1 and b not in table]


def fault_text(frame: str, axis: int, intlk: int, swflt: int) -> str:
    what = names(intlk, INTLK_BITS) + names(swflt, SWFLT_BITS)
    return f"{frame} axis ({axis}): " + (", ".join(what) or "interlock open")


def ecp_fault_text(frame: str, axis: int, word: int) -> str:
    return f"{frame} axis ({axis}): " + ", ".join(names(word & sum(1 << b for b in ECP_FAULT_BITS), ECP_FAULT_BITS))
