"""Resource figures of crane-bridge (docs/reliability.md, "Resource bounds"); a measurement, not a
test, and not part of tests/run.sh (the hour takes minutes):

    CRANE_FMU=target/fmu/CraneAirship.fmu CRANE_BRIDGE=target/debug/crane-bridge \\
        python tests/bench_resources.py [--hours 1] [--realtime-seconds 20]

1. Memory over a lockstep run of `--hours` simulated hours (the stand-in autopilot as fast as it
   answers) with a ground station asking for every stream at 1 kHz and for parameters without
   pause: VmRSS at the start and the end, VmHWM, the wall time.
2. The plant loop's worst step in real time (100 steps/s, the default rate) without a ground
   station and with one asking for every stream at the 1 kHz maximum: overruns, worst step.
"""

import argparse
import pathlib
import sys
import tempfile

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent / "system"))

import resources  # noqa: E402


def fmu():
    import os
    from conftest import ROOT
    return os.environ.get("CRANE_FMU", str(ROOT / "target" / "fmu" / "CraneAirship.fmu"))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--realtime-seconds", type=float, default=20.0)
    ap.add_argument("--rate", type=float, default=100.0)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        r = resources.lockstep_run(fmu(), pathlib.Path(d), a.hours * 3600.0, sample_every=1.0)
    growth = (r["rss_end_kb"] - r["rss_start_kb"]) / r["rss_start_kb"]
    print(f"lockstep {a.hours:g} h simulated ({r['steps']} steps) in {r['wall_s']:.1f} s wall "
          f"({r['steps'] / r['wall_s']:.0f} steps/s)")
    print(f"  VmRSS start {r['rss_start_kb']} kB, end {r['rss_end_kb']} kB ({100 * growth:+.2f} %), "
          f"max sampled {r['rss_max_kb']} kB, VmHWM {r['hwm_kb']} kB ({r['samples']} samples)")
    print(f"  station received {sum(r['received'].values())} messages: {r['received']}")
    for busy in (False, True):
        with tempfile.TemporaryDirectory() as d:
            r = resources.realtime_run(fmu(), pathlib.Path(d), a.realtime_seconds, a.rate, busy)
        what = "every stream at 1 kHz" if busy else "no ground station"
        n = sum(r["received"].values())
        print(f"real time {a.rate:g} steps/s, {a.realtime_seconds:g} s, {what}: {r['steps']} steps, "
              f"{r['overruns']} overruns, worst step {r['worst_step_ms']:.3f} ms "
              f"(deadline {1e3 / a.rate:.1f} ms); station received {n} messages "
              f"({n / a.realtime_seconds:.0f}/s): {r['received']}")


if __name__ == "__main__":
    main()
