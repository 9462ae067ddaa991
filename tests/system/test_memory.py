"""The memory check can fail: tests/native/valgrind.sh (the FMU under valgrind's memcheck, run in
full by tests/run.sh) exits non-zero when the host leaks a buffer, reads a byte past a buffer or
unloads the FMU with an instance still alive, and passes on the same short run without the
defect, loads and unloads of the binary included (docs/reliability.md)."""

import os
import pathlib
import shutil
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "tests" / "native" / "valgrind.sh"

pytestmark = pytest.mark.skipif(
    shutil.which("valgrind") is None or shutil.which("cc") is None,
    reason="valgrind or cc is not installed (tests/run.sh installs valgrind with apt-get)",
)


def memcheck(fmu_path, *flags):
    """Runs the script on a short sequence (3 cycles) and returns its exit status and output."""
    env = dict(os.environ, CRANE_FMU=fmu_path)
    run = subprocess.run(["bash", str(SCRIPT), "--cycles", "3", *flags], env=env,
                         capture_output=True, text=True, timeout=1800)
    return run.returncode, run.stdout + run.stderr


def test_a_short_run_passes(fmu_path):
    # With the stale-handle calls (freed, reused, never-allocated handles): each must be fmi2Error
    # without memcheck seeing a read of freed memory.
    status, out = memcheck(fmu_path, "--stale-handles")
    assert status == 0, out
    assert "ERROR SUMMARY: 0 errors" in out
    assert "valgrind.sh: ok (10 scenario rows bit-identical" in out


def heap_in_use(out):
    """Bytes memcheck still finds in use at exit: possibly lost plus still reachable."""
    total = 0
    for kind in ("possibly lost:", "still reachable:"):
        line = next(l for l in out.splitlines() if kind in l)
        total += int(line.split(kind)[1].split("bytes")[0].replace(",", ""))
    return total


def test_a_definite_leak_fails(fmu_path):
    status, out = memcheck(fmu_path, "--leak-host-buffer")
    assert status != 0, out
    lost = [line for line in out.splitlines() if "definitely lost:" in line]
    assert lost and "4,096 bytes in 1 blocks" in lost[0], out


def test_a_forgotten_instance_stays_held_by_the_registry(fmu_path, monkeypatch):
    # With the binary kept loaded, an instance the master never frees is not lost memory: the
    # handle registry (docs/reliability.md, "Handles") keeps it, reachable, until the process
    # ends. memcheck shows it as memory in use at exit, more than the clean run's.
    monkeypatch.setenv("VALGRIND_KEEP_LOADED", "1")
    clean_status, clean = memcheck(fmu_path)
    status, out = memcheck(fmu_path, "--leak-one-instance")
    assert clean_status == 0 and status == 0, out
    grown = heap_in_use(out) - heap_in_use(clean)
    # An instance holds its model, variable index and logger name: well over 10 KB.
    assert grown > 10_000, (grown, out)


def test_a_forgotten_instance_is_lost_when_the_binary_is_unloaded(fmu_path):
    # Unloaded with an instance alive (the master's error), the registry that held it goes with
    # the library's memory: the instance is definitely lost, and with it the tables, which the
    # FMU does not free while an instance may still use them. The check fails the run.
    status, out = memcheck(fmu_path, "--leak-one-instance")
    assert status != 0, out
    lost = [line for line in out.splitlines() if "definitely lost:" in line]
    assert lost and not lost[0].split("definitely lost:")[1].strip().startswith("0 bytes"), out


def test_an_invalid_read_fails(fmu_path):
    status, out = memcheck(fmu_path, "--invalid-read")
    assert status != 0, out
    assert "Invalid read of size 1" in out, out


def test_unloading_loses_nothing(fmu_path, monkeypatch):
    # Four loads, cycles and unloads before the main run (which unloads too): before the FMU
    # freed its tables at unload, each one lost about 37 KB (docs/reliability.md, Memory).
    monkeypatch.setenv("VALGRIND_RELOADS", "4")
    status, out = memcheck(fmu_path)
    assert status == 0, out
    assert "host: 4 loads and unloads" in out, out
    for kind in ("definitely lost:", "indirectly lost:"):
        line = next(l for l in out.splitlines() if kind in l)
        assert line.split(kind)[1].strip().startswith("0 bytes in 0 blocks"), out
