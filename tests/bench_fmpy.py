"""Benchmark (not a test): the FMU driven by fmpy. Prints the cost of one 10 ms fmi2DoStep
through fmpy's low-level API in a Python loop, and the wall time of simulate_fmu for the
paper's 100 s scenario, planar and with motion = spatial (a 40° gust). Run:
tests/.venv/bin/python tests/bench_fmpy.py [FMU]"""

import sys
import time

sys.path.insert(0, __import__("pathlib").Path(__file__).with_name("system").as_posix())

from fmpy import simulate_fmu  # noqa: E402

from helpers import Crane  # noqa: E402

fmu = sys.argv[1] if len(sys.argv) > 1 else "target/fmu/CraneAirship.fmu"

n = 20000


def step_loop(**start):
    """Seconds per 10 ms doStep of fmpy's low-level API in a Python loop of n steps."""
    crane = Crane(fmu)
    crane.start(**start)
    t0 = time.perf_counter()
    for k in range(n):
        crane.fmu.doStep(k * 0.01, 0.01)
    loop = (time.perf_counter() - t0) / n
    crane.free()
    return loop


print(f"fmpy low-level doStep loop: {step_loop() * 1e6:.2f} us per 10 ms step ({n} steps)")

for output_interval in [0.01]:
    best = min(
        (lambda: (lambda s: (simulate_fmu(fmu, output_interval=output_interval, stop_time=100.0),
                              time.perf_counter() - s)[1])(time.perf_counter()))()
        for _ in range(5)
    )
    print(f"fmpy simulate_fmu, 100 s at {output_interval} s: {best * 1e3:.1f} ms (best of 5)")

# Model Exchange: fmpy's CVode integrates the FMU's derivatives (docs/fmu.md, Model Exchange), at
# the relative tolerance test_model_exchange.py uses and at fmpy's default, against CS above.
for rtol in [1e-10, 1e-4]:
    best = min(
        (lambda: (lambda s: (simulate_fmu(fmu, fmi_type="ModelExchange", solver="CVode",
                                          relative_tolerance=rtol, output_interval=0.01, stop_time=100.0),
                              time.perf_counter() - s)[1])(time.perf_counter()))()
        for _ in range(3)
    )
    print(f"fmpy simulate_fmu ModelExchange (CVode, rtol {rtol:g}), 100 s at 0.01 s: {best * 1e3:.1f} ms (best of 3)")

# motion = spatial (docs/spatial.md §8): the 3-D model with a 40° gust, one fixed 10 ms internal
# step per doStep.
SPATIAL = {"motion": 2, "model": 2, "gust__direction": 0.6981317007977318}
print(f"spatial: fmpy low-level doStep loop: {step_loop(**SPATIAL) * 1e6:.2f} us per 10 ms step ({n} steps)")
start = {k.replace("__", "."): v for k, v in SPATIAL.items()}
best = min(
    (lambda: (lambda s: (simulate_fmu(fmu, output_interval=0.01, stop_time=100.0, start_values=start),
                          time.perf_counter() - s)[1])(time.perf_counter()))()
    for _ in range(5)
)
print(f"spatial: fmpy simulate_fmu, 100 s at 0.01 s: {best * 1e3:.1f} ms (best of 5)")
