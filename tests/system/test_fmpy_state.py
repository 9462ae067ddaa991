"""Serialized FMU states continue bit-identically, in the same and in another process, and
damaged states are refused."""

import subprocess
import sys
import textwrap

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from helpers import Crane


def saved_run(fmu_path, log=None):
    crane = Crane(fmu_path, log=log)
    crane.start(model=2, gust__A=500.0, init__theta=0.02)
    crane.run(0.01, 1500)
    state = crane.fmu.getFMUstate()
    blob = bytes(crane.fmu.serializeFMUstate(state))
    crane.fmu.freeFMUstate(state)
    t = crane.t
    rest = crane.run(0.01, 1500)
    return crane, blob, t, rest


def test_deserialized_state_in_a_fresh_instance_continues_bit_identically(fmu_path):
    crane, blob, t, rest = saved_run(fmu_path)
    fresh = Crane(fmu_path, name="fresh")
    state = fresh.fmu.deSerializeFMUstate(blob)
    fresh.fmu.setFMUstate(state)
    fresh.fmu.freeFMUstate(state)
    fresh.t = t
    assert np.array_equal(fresh.run(0.01, 1500), rest)
    crane.free()
    fresh.free()


def test_deserialized_state_in_another_process_continues_bit_identically(fmu_path, tmp_path):
    crane, blob, t, rest = saved_run(fmu_path)
    crane.free()
    (tmp_path / "state.bin").write_bytes(blob)
    script = textwrap.dedent(f"""
        import sys, numpy as np
        sys.path.insert(0, {str(__import__('pathlib').Path(__file__).parent)!r})
        from helpers import Crane
        c = Crane({fmu_path!r}, name="other-process")
        s = c.fmu.deSerializeFMUstate(open({str(tmp_path / 'state.bin')!r}, "rb").read())
        c.fmu.setFMUstate(s)
        c.fmu.freeFMUstate(s)
        c.t = {t!r}
        np.save({str(tmp_path / 'rest.npy')!r}, c.run(0.01, 1500))
        c.free()
    """)
    subprocess.run([sys.executable, "-c", script], check=True)
    assert np.array_equal(np.load(tmp_path / "rest.npy"), rest)


def test_damaged_states_are_refused_for_their_reason_and_the_instance_lives_on(fmu_path):
    log = []
    crane, blob, t, rest = saved_run(fmu_path, log)
    rng = np.random.default_rng(7)
    flipped = bytearray(blob)
    flipped[len(blob) // 2] ^= 0x10
    other_guid = blob.replace(b"{", b"[", 1)
    # Each damage and the reason the FMU must log for it (fmu/fmi2/src/state.rs checks the
    # length, magic, version, GUID, then the checksum, so each case reaches its own check).
    damaged = {
        "truncated": (blob[: len(blob) - 9], "checksum mismatch"),
        "empty-ish": (blob[:10], "too short (10 bytes)"),
        "one byte flipped": (bytes(flipped), "checksum mismatch"),
        "other GUID": (other_guid, "serialized state is for GUID ["),
        "other version": (blob[:8] + b"\x03\x00\x00\x00" + blob[12:], "format version 3, this FMU reads versions 1 to 2"),
        "random": (rng.integers(0, 256, len(blob), dtype=np.uint8).tobytes(), "bad magic"),
    }
    for what, (data, reason) in damaged.items():
        del log[:]
        with pytest.raises(FMICallException) as e:
            crane.fmu.deSerializeFMUstate(data)
        assert e.value.status == 3, (what, e.value)       # fmi2Error: refused, not fatal
        assert any(reason in message for _, _, message in log), (what, log)
    # Still usable: it steps on from where it was.
    before = crane.get()
    crane.run(0.01, 10)
    assert not np.array_equal(before, crane.get())
    crane.free()
