"""lerobot_transporter.machine: the CPU model and flags read from a cpuinfo file."""

from lerobot_transporter.machine import cpu_flags, cpu_model

CPUINFO = """processor\t: 0
vendor_id\t: AuthenticAMD
model name\t: AMD EPYC 7B13
flags\t\t: fpu sse2 avx2 fma
"""


def test_model_and_flags_from_cpuinfo(tmp_path):
    path = tmp_path / "cpuinfo"
    path.write_text(CPUINFO)
    assert cpu_model(str(path)) == "AMD EPYC 7B13"
    assert cpu_flags(str(path)) == {"fpu", "sse2", "avx2", "fma"}


def test_missing_cpuinfo_gives_a_guess_and_no_flags(tmp_path):
    assert cpu_flags(str(tmp_path / "none")) == set()
    assert isinstance(cpu_model(str(tmp_path / "none")), str)
