"""The machine record every benchmark writes: CPU model and vector extensions, so that two
tables from different CPUs are never mistaken for one another."""

from stairloc.benchmarks.machine import machine_line, machine_record
from stairloc.inference.cpu import read_cpuinfo, vector_extensions

XEON = """processor\t: 0
vendor_id\t: GenuineIntel
model name\t: Intel(R) Xeon(R) Processor
flags\t\t: fpu sse sse2 avx fma avx2 avx512f avx512bw avx512_vnni avx512_bf16 amx_tile amx_int8
processor\t: 1
model name\t: Intel(R) Xeon(R) Processor
flags\t\t: fpu
"""
EPYC = """processor\t: 0
vendor_id\t: AuthenticAMD
cpu family\t: 25
model\t\t: 1
model name\t: AMD EPYC 7B13
flags\t\t: fpu sse sse2 avx fma avx2 bmi2
processor\t: 1
cpu family\t: 99
model\t\t: 99
"""
GRAVITON = """processor\t: 0
BogoMIPS\t: 243.75
Features\t: fp asimd evtstrm aes pmull sha1 sha2 crc32 atomics fphp asimdhp asimddp sve
CPU implementer\t: 0x41
"""


def test_cpuinfo_gives_model_and_extensions(tmp_path):
    for text, model, ext in (
            (XEON, "Intel(R) Xeon(R) Processor",
             ["AVX2", "FMA", "AVX-512", "AVX-512 VNNI", "AVX-512 BF16", "AMX", "AMX-INT8"]),
            (EPYC, "AMD EPYC 7B13 (family 25, model 1)", ["AVX2", "FMA"]),
            (GRAVITON, None, ["NEON", "NEON dot product", "SVE"])):
        path = tmp_path / "cpuinfo"
        path.write_text(text)
        got_model, flags = read_cpuinfo(path)
        assert got_model == model and vector_extensions(flags) == ext
    assert read_cpuinfo(tmp_path / "none") == (None, set())


def test_machine_record_and_line():
    rec = machine_record()
    assert {"cpu", "arch", "vector_extensions", "cores", "python", "numpy",
            "onnxruntime"} <= set(rec)
    assert rec["cores"] >= 1 and rec["cpu"]
    line = machine_line(rec)
    assert rec["cpu"] in line and f"{rec['cores']} cores" in line
    assert all(e in line for e in rec["vector_extensions"])
