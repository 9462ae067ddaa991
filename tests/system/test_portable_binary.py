"""The packaged FMU's binary is portable: it needs no glibc newer than 2.17 (manylinux2014,
CentOS 7), and it computes exactly what a native build of the same source computes.

The packaged FMU ($CRANE_FMU, tests/run.sh) must be the portable build (bridge/portable-toolchain.sh
installed, crane-package built it with cargo-zigbuild). The native build to compare with is
$CRANE_NATIVE_FMU, else packaged here by `crane-package --native`.
"""

import os
import pathlib
import re
import shutil
import subprocess
import time
import zipfile

import numpy as np
import pytest
from fmpy import simulate_fmu

from conftest import ROOT
from helpers import OUTPUTS

PORTABLE_GLIBC = (2, 17)
SO = "binaries/linux64/CraneAirship.so"


def _version(text):
    return tuple(int(x) for x in text.split("."))


def _so(fmu, folder):
    with zipfile.ZipFile(fmu) as z:
        z.extract(SO, folder)
    return str(pathlib.Path(folder) / SO)


def glibc_versions_readelf(so):
    """{(library, "GLIBC_x.y")} from the version-needs section, `readelf -V`."""
    out = subprocess.run(["readelf", "-V", "-W", so], capture_output=True, text=True, check=True).stdout
    needs = out.split("Version needs section", 1)
    assert len(needs) == 2, f"no version-needs section in\n{out}"
    found, library = set(), None
    for line in needs[1].splitlines():
        m = re.search(r"File: (\S+)", line)
        if m:
            library = m.group(1)
        m = re.search(r"Name: (GLIBC_\S+)", line)
        if m:
            found.add((library, m.group(1)))
    return found


def glibc_symbols_objdump(so):
    """{(symbol, "GLIBC_x.y")} of the undefined dynamic symbols, `objdump -T`."""
    out = subprocess.run(["objdump", "-T", "-w", so], capture_output=True, text=True, check=True).stdout
    return {(m.group(2), m.group(1)) for m in re.finditer(r"\*UND\*\s+\S+\s+\(?(GLIBC_[\d.]+)\)?\s+(\S+)", out)}


def newer_than(versions, limit):
    return sorted(v for v in versions if _version(v.removeprefix("GLIBC_")) > limit)


def test_binary_needs_no_glibc_symbol_version_newer_than_2_17(fmu_path, tmp_path):
    so = _so(fmu_path, tmp_path)
    needs = glibc_versions_readelf(so)
    assert needs, "the binary references no GLIBC version at all"
    too_new = newer_than({v for _, v in needs}, PORTABLE_GLIBC)
    symbols = glibc_symbols_objdump(so)
    # Name the symbols behind any too-new version (objdump -T), so a failure says what to fix.
    culprits = sorted(s for s in symbols if s[1] in too_new)
    assert not too_new, f"needs {too_new} (> glibc 2.17) through {culprits}: not the portable build " \
                        f"(run bridge/portable-toolchain.sh, then crane-package)"
    # objdump's per-symbol view agrees: every imported symbol's version is one readelf lists.
    assert symbols and {v for _, v in symbols} <= {v for _, v in needs}, (symbols, needs)
    assert not newer_than({v for _, v in symbols}, PORTABLE_GLIBC)


def test_documentation_states_the_portable_requirement(fmu_path):
    doc = zipfile.ZipFile(fmu_path).read("documentation/index.html").decode()
    assert "needs glibc 2.17 or newer (built for glibc 2.17: target x86_64-unknown-linux-gnu.2.17" in doc
    assert "glibc 2.17 or newer" in (ROOT / "docs" / "fmu.md").read_text()


@pytest.fixture(scope="session")
def native_fmu(tmp_path_factory):
    """The same FMU built natively (against this machine's glibc)."""
    if os.environ.get("CRANE_NATIVE_FMU"):
        return os.environ["CRANE_NATIVE_FMU"]
    out = tmp_path_factory.mktemp("native") / "CraneAirship.fmu"
    # The packager tests/run.sh has just built (dev profile; a release one if that is all there
    # is), else cargo run (which builds it). The FMU binary it builds is a release build either way.
    built = [ROOT / "target" / p / "crane-package" for p in ("debug", "release")]
    packager = next((p for p in built if p.is_file()), None)
    if packager:
        cmd = [str(packager)]
    else:
        cargo = shutil.which("cargo")
        assert cargo, "cargo is needed to build the native FMU"
        cmd = [cargo, "run", "--locked", "-q", "-p", "bridge", "--bin", "crane-package", "--"]
    run = subprocess.run(cmd + ["--native", str(out)], cwd=ROOT, capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "native build" in run.stdout, run.stdout
    return str(out)


def _run(fmu, **start_values):
    t0 = time.perf_counter()
    r = simulate_fmu(fmu, output_interval=0.01, stop_time=100.0, start_values=start_values, output=OUTPUTS)
    return r, time.perf_counter() - t0


@pytest.mark.parametrize("model", [1, 2])
def test_portable_and_native_builds_give_bit_identical_scenarios(fmu_path, native_fmu, tmp_path, model):
    portable_so = pathlib.Path(_so(fmu_path, tmp_path / "p")).read_bytes()
    native_so = pathlib.Path(_so(native_fmu, tmp_path / "n")).read_bytes()
    if portable_so == native_so:
        pytest.skip("the packaged FMU is itself a native build")
    portable, t_portable = _run(fmu_path, model=model)
    native, t_native = _run(native_fmu, model=model)
    assert len(portable) == len(native) == 10001
    assert np.array_equal(portable["time"], native["time"])
    for name in OUTPUTS:
        # Bit for bit: same rustc and code generation; only the linker and the symbol versions
        # differ. Both call this machine's libm at run time: the portable binary its exp, pow,
        # hypot@GLIBC_2.2.5 (the compat wrappers), the native one exp@2.29, pow@2.29,
        # hypot@2.35, which run the same implementations. (On an older glibc its own libm
        # answers, which may differ in the last bit: true of any dynamically linked build.)
        assert portable[name].tobytes() == native[name].tobytes(), name
    print(f"\n100 s scenario, model {model}: portable {t_portable:.2f} s, native {t_native:.2f} s")
