"""Whether bf16 autocast is fast on this CPU, and the warning for when it is not.

bf16 autocast on a CPU is fast only where the CPU has bf16 matrix units (Intel AMX, or
AVX512-BF16 on Intel and AMD Zen 4). Without them PyTorch emulates bf16 and a training step is
several times *slower* than fp32: 7-9x for the Combined VAE and 11-13x for the CNN, one thread,
on a 2-core AMD EPYC with AVX2 only (``benchmarks/bench_precision.py``). So the CPU configs train in fp32, and
asking for bf16 where it is slow logs one warning before any work.
"""

from __future__ import annotations

import logging
from pathlib import Path

log = logging.getLogger(__name__)

#: /proc/cpuinfo flags that make CPU bf16 autocast faster than fp32.
BF16_FLAGS = ("amx_bf16", "avx512_bf16")


def cpu_has_bf16_units(cpuinfo: str | Path = "/proc/cpuinfo") -> bool | None:
    """True if the CPU lists a bf16 unit flag, False if it lists flags but none of them, None if
    the flags cannot be read (not Linux): then nothing is claimed either way."""
    try:
        text = Path(cpuinfo).read_text()
    except OSError:
        return None
    flags = set()
    for line in text.splitlines():
        if line.startswith("flags"):
            flags.update(line.split(":", 1)[-1].split())
    if not flags:
        return None
    return any(f in flags for f in BF16_FLAGS)


def warn_if_bf16_is_slow(precision: str, key: str, *, on_cpu: bool, fp32: str,
                         cpuinfo: str | Path = "/proc/cpuinfo") -> str | None:
    """Log (and return) a warning when ``precision`` asks for bf16 on a CPU without bf16 units.

    ``key`` names the setting and ``fp32`` its fp32 value, for the fix the warning gives. It is a
    warning, not an error: the run is still correct, only slower, and the user may want the
    bf16 numbers.
    """
    if not on_cpu or "bf16" not in str(precision) or cpu_has_bf16_units(cpuinfo) is not False:
        return None
    msg = (f"{key}={precision} on a CPU without bf16 units ({' or '.join(BF16_FLAGS)} in /proc/cpuinfo): "
           f"bf16 autocast is emulated and several times slower than fp32 here. Use {key}={fp32}.")
    log.warning(msg)
    return msg
