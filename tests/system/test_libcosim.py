"""DNV's libcosim (FMI Library inside, strict about the XML) loads and simulates the FMU with
no error in its log, and its result equals fmpy's."""

import subprocess
import sys
import textwrap

import numpy as np
from fmpy import simulate_fmu

NAMES = ["airship.x", "cuboid.x", "cable.theta", "cable.delta"]


def test_libcosim_simulates_cleanly_and_equals_fmpy(fmu_path, tmp_path):
    # In a subprocess: libcosim logs from C++ to stdout, and aborts the process on some errors.
    script = textwrap.dedent(f"""
        import numpy as np
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimSlave import CosimLocalSlave
        from libcosimpy.CosimObserver import CosimObserver
        from libcosimpy.CosimEnums import CosimVariableType
        from libcosimpy.CosimLogging import log_output_level, CosimLogLevel
        log_output_level(CosimLogLevel.INFO)
        ex = CosimExecution.from_step_size(step_size=10_000_000)   # 10 ms in ns
        idx = ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path={fmu_path!r}, instance_name="crane"))
        refs = {{v.name.decode(): v.reference for v in ex.slave_variables(idx)}}
        obs = CosimObserver.create_time_series()
        ex.add_observer(observer=obs)
        for n in {NAMES!r}:
            obs.start_time_series(idx, value_reference=refs[n], variable_type=CosimVariableType.REAL)
        assert ex.simulate_until(target_time=100_000_000_000)
        out = []
        for n in {NAMES!r}:
            t, steps, v = obs.time_series_real_samples(slave_index=idx, value_reference=refs[n],
                                                       from_step=1, sample_count=10000)
            out.append(v)
        np.save({str(tmp_path / 'cosim.npy')!r}, np.array(out))
        print("DONE", np.array(t)[-1])
    """)
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    log = run.stdout + run.stderr
    assert run.returncode == 0, log[-4000:]
    assert "DONE" in log
    assert "[error]" not in log, [l for l in log.splitlines() if "[error]" in l]
    assert "FMI Library" not in log or "[warning] [FMI Library" not in log, log[-4000:]
    cosim = np.load(tmp_path / "cosim.npy")
    assert cosim.shape == (4, 10000)
    ref = simulate_fmu(fmu_path, output_interval=0.01, stop_time=100.0, output=NAMES)
    for k, n in enumerate(NAMES):
        ours = ref[n][1:]
        scale = np.max(np.abs(ours))
        assert np.max(np.abs(cosim[k] - ours)) <= 1e-12 * scale, n
