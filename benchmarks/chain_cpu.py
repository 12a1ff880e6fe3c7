"""CPU per call of the MAVLink chain's hot functions (docs/mavlink.md, "CPU of a real-time flight").

    python benchmarks/chain_cpu.py
    # an older commit's numbers, in the same sitting:
    git archive 6757f92 src/formation_core/formation_core src/mavlink_bridge/mavlink_bridge | tar -x -C /tmp/old
    PYTHONPATH=/tmp/old/src/formation_core:/tmp/old/src/mavlink_bridge:$PYTHONPATH python benchmarks/chain_cpu.py

Times, with ``time.thread_time`` (this thread's CPU: another process's load does not count,
though a loaded machine's cache misses still slow each call), the median of 5 loops of: the
bridge's eq. 4 setpoint (``SetpointSolver.solve``, aerobatic airframe, altitude hold, 45 m/s),
one 20 ms physics step of the point-mass vehicle flying that setpoint in GUIDED, and one
telemetry round of the vehicle (its 5 streamed messages built and encoded). Prints the
setpoint's quaternion too, so two versions can be checked to give the same one.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from mavlink_bridge.airframe_id import load_bridge_airframe
from mavlink_bridge.bridge import Limits, MismatchCorrector, SetpointSolver, VehicleSample

import formation_core
from mavlink_bridge import vehicle as vehicle_mod

ROOT = Path(__file__).resolve().parents[1]
AIRFRAME = ROOT / "scenarios" / "airframes" / "aerobatic.yaml"


def per_call_us(fn: Callable[[], object], n: int = 1000, loops: int = 5) -> float:
    """Median over ``loops`` of the thread CPU per call of ``fn`` [us]."""
    fn()
    out = []
    for _ in range(loops):
        t = time.thread_time()
        for _ in range(n):
            fn()
        out.append((time.thread_time() - t) / n * 1e6)
    return statistics.median(out)


def main() -> int:
    print(f"formation_core from {Path(formation_core.__file__).parent}")
    airframe, throttle_map = load_bridge_airframe(str(AIRFRAME))
    limits = Limits(
        bank_max=1.2, n_max=5.0, n_min=-1.0, pitch_max=0.5, pitch_min=-0.5, throttle_max=1.0, throttle_min=0.0
    )
    corrector = MismatchCorrector(ki=0.0, limit=3.0, estimate_wind=False)
    solver = SetpointSolver(airframe, limits, "hold", corrector, throttle_map=throttle_map)
    sample = VehicleSample(
        seq=1,
        time_boot_ms=1000,
        received=0.0,
        p=np.array([0.0, 0.0, 300.0]),
        v=np.array([45.0, 1.0, 0.0]),
        a=np.zeros(3),
    )
    u = np.array([1.0, 3.0, 0.0])
    result = solver.solve(sample, u)
    print(f"eq. 4 setpoint (SetpointSolver.solve): {per_call_us(lambda: solver.solve(sample, u)):.0f} us")
    print(f"  q = {tuple(float(c) for c in result.command.q)}, thrust {float(result.command.thrust)!r}")
    args = vehicle_mod.build_parser().parse_args(
        [
            *("--sysid", "1", "--listen", "udp:127.0.0.1:0", "--airframe", str(AIRFRAME)),
            *("--rate", "20", "--physics-rate", "50", "--initial=-800,0,300,45,0"),
        ]
    )
    with open("/dev/null", "w") as sink:
        server = vehicle_mod.VehicleServer(args, out=sink)
        model = server.model
        model.armed = True
        model.set_mode(vehicle_mod.mavlink.PLANE_MODE_GUIDED)
        model.set_setpoint(tuple(float(c) for c in result.command.q), float(result.command.thrust), 0.0)
        print(f"vehicle physics step (20 ms): {per_call_us(lambda: model.step(0.02, 0.01)):.0f} us")

        def telemetry_round() -> None:
            for name in vehicle_mod.STREAMED:
                server.codec.encode(server.telemetry(name))

        print(
            f"vehicle telemetry round ({len(vehicle_mod.STREAMED)} messages): "
            f"{per_call_us(telemetry_round, 300):.0f} us"
        )
        server.sock.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
