"""The precision default: bf16 only where the CPU multiplies bf16 natively."""

import pytest

from stereo_lightning.machine import hardware


@pytest.fixture(autouse=True)
def no_override(monkeypatch):
    monkeypatch.delenv(hardware.PRECISION_ENV, raising=False)


@pytest.mark.parametrize(
    ("flags", "expected"),
    [
        ({"avx2", "amx_bf16", "amx_tile"}, "bf16"),
        ({"avx512f", "avx512_bf16"}, "bf16"),
        ({"avx2", "avx512f"}, "fp32"),  # an AMD EPYC without bf16 units
        (set(), "fp32"),
    ],
)
def test_bf16_where_the_flags_say_it_is_native(flags, expected):
    assert hardware.default_precision(frozenset(flags)) == expected
    lightning = {"bf16": "bf16-mixed", "fp32": "32-true"}[expected]
    assert hardware.default_trainer_precision(frozenset(flags)) == lightning


def test_the_environment_overrides_the_flags(monkeypatch):
    monkeypatch.setenv(hardware.PRECISION_ENV, "fp32")
    assert hardware.default_precision(frozenset({"amx_bf16"})) == "fp32"
    monkeypatch.setenv(hardware.PRECISION_ENV, "half")
    with pytest.raises(ValueError, match="must be bf16 or fp32"):
        hardware.default_precision()


def test_flags_and_model_are_read_from_a_cpuinfo_file(tmp_path):
    cpuinfo = tmp_path / "cpuinfo"
    cpuinfo.write_text(
        "processor\t: 0\nmodel name\t: Test CPU 9000\nflags\t\t: fpu sse avx512_bf16\n"
    )
    assert hardware.cpu_model(cpuinfo) == "Test CPU 9000"
    assert "avx512_bf16" in hardware.cpu_flags.__wrapped__(cpuinfo)


def test_bf16_is_named_emulated_only_without_the_flags():
    reason = hardware.emulation_reason("bf16-mixed", frozenset({"avx2"}))
    assert reason and "emulated" in reason and "amx_bf16" in reason
    assert hardware.emulation_reason("bf16", frozenset({"amx_bf16"})) is None
    assert hardware.emulation_reason("fp32", frozenset({"avx2"})) is None


@pytest.mark.parametrize(
    ("flags", "kind"),
    [
        ({"avx2", "avx512f"}, "(no bf16 units)"),
        ({"avx512f", "avx512_bf16"}, "(avx512_bf16)"),
        ({"amx_bf16", "avx512_bf16"}, "(amx_bf16 + avx512_bf16)"),
    ],
)
def test_a_benchmark_record_names_the_bf16_units_beside_the_model(monkeypatch, flags, kind):
    """Both AMD EPYC types report the same model name; the record tells them apart."""
    from stereo_lightning.machine.benchrecord import record

    monkeypatch.setattr(hardware, "cpu_flags", lambda: frozenset(flags))
    monkeypatch.setattr(hardware, "cpu_model", lambda: "AMD EPYC")
    machine = record("x", 1.0, "ms")["machine"]
    assert machine.startswith(f"AMD EPYC {kind}, ") and " cores, Python " in machine
