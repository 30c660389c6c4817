"""The bf16-on-CPU warning: it fires only where bf16 autocast would be emulated (slow)."""

from __future__ import annotations

import logging

from bc_lightning.cpu_bf16 import cpu_has_bf16_units, warn_if_bf16_is_slow

AVX2_ONLY = "processor\t: 0\nflags\t\t: fpu sse sse2 avx avx2 fma\n\nprocessor\t: 1\nflags\t\t: fpu sse sse2 avx avx2 fma\n"
AMX = "processor\t: 0\nflags\t\t: fpu sse avx2 avx512f avx512_bf16 amx_bf16 amx_tile\n"


def test_cpu_flags_are_read_from_cpuinfo(tmp_path):
    (tmp_path / "avx2").write_text(AVX2_ONLY)
    (tmp_path / "amx").write_text(AMX)
    (tmp_path / "empty").write_text("processor\t: 0\n")
    assert cpu_has_bf16_units(tmp_path / "avx2") is False
    assert cpu_has_bf16_units(tmp_path / "amx") is True
    assert cpu_has_bf16_units(tmp_path / "empty") is None, "no flags listed: nothing claimed"
    assert cpu_has_bf16_units(tmp_path / "missing") is None, "not Linux: nothing claimed"


def test_bf16_warning_names_the_setting_and_the_fix(tmp_path, caplog):
    (tmp_path / "avx2").write_text(AVX2_ONLY)
    (tmp_path / "amx").write_text(AMX)
    slow = tmp_path / "avx2"
    with caplog.at_level(logging.WARNING, logger="bc_lightning.cpu_bf16"):
        msg = warn_if_bf16_is_slow("bf16-mixed", "trainer.precision", on_cpu=True, fp32="32-true", cpuinfo=slow)
    assert msg and "trainer.precision=bf16-mixed" in msg and "Use trainer.precision=32-true." in msg
    assert [r.getMessage() for r in caplog.records] == [msg]
    assert warn_if_bf16_is_slow("bf16", "precision", on_cpu=True, fp32="fp32", cpuinfo=slow).endswith(
        "Use precision=fp32.")
    # Silent where bf16 is fast, off the CPU, for fp32, and where the flags cannot be read.
    assert warn_if_bf16_is_slow("bf16-mixed", "trainer.precision", on_cpu=True, fp32="32-true",
                                cpuinfo=tmp_path / "amx") is None
    assert warn_if_bf16_is_slow("bf16-mixed", "trainer.precision", on_cpu=False, fp32="32-true", cpuinfo=slow) is None
    assert warn_if_bf16_is_slow("32-true", "trainer.precision", on_cpu=True, fp32="32-true", cpuinfo=slow) is None
    assert warn_if_bf16_is_slow("bf16-mixed", "trainer.precision", on_cpu=True, fp32="32-true",
                                cpuinfo=tmp_path / "missing") is None
