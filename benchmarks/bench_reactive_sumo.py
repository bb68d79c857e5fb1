"""libsumo alone, as reactive traffic drives it: a SUMO step and the egos' ``moveToXY`` on a tiled four-way.

    python benchmarks/bench_reactive_sumo.py --tiles 32 [--keep-route 1 | 2 | none] [--steps 150] [SUMO_ARG ...]

Each tile holds 3 targets (west->east, east->west, north->south) and, unless ``--keep-route none``, one ego
on its route (south->north) put by ``vehicle.moveToXY(..., keepRoute=K)`` + ``setSpeed`` before every step
(speed mode 0), as :mod:`env.targets.reactive` does. Prints the CPU time [ms] per step of the moves, of SUMO's
step and of reading the subscriptions. Further arguments go to SUMO (e.g. ``--collision.check-junctions true``).
"""

from __future__ import annotations

import argparse
import time

import libsumo as ls

from sumo_net.build import build_net, tile_origin
from sumo_net.layout import FOUR_WAY


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tiles", type=int, default=32)
    p.add_argument("--keep-route", default="1", choices=("1", "2", "none"))
    p.add_argument("--steps", type=int, default=150)
    args, sumo_args = p.parse_known_args()
    n = args.tiles
    net = build_net(FOUR_WAY, tiles=n)
    ls.start(["sumo", "-n", str(net), "--step-length", "0.1", "--no-step-log", "true", "--no-warnings", "true",
              "--collision.action", "none", "--time-to-teleport", "-1", *sumo_args])  # fmt: skip
    try:
        ls.vehicletype.copy("DEFAULT_VEHTYPE", "ego")
        c = ls.constants
        for k in range(n):
            p = f"k{k}_"
            for a, b in (("W_in", "E_out"), ("E_in", "W_out"), ("N_in", "S_out")):
                ls.route.add(f"r{k}{a}", [p + a, p + b])
                ls.vehicle.add(f"v{k}{a}", f"r{k}{a}", depart="now", departPos="5", departSpeed="3")
                ls.vehicle.subscribe(f"v{k}{a}", (c.VAR_POSITION, c.VAR_ANGLE, c.VAR_SPEED))
            if args.keep_route != "none":
                ls.route.add(f"e{k}", [p + "S_in", p + "N_out"])
                ls.vehicle.add(f"e{k}", f"e{k}", typeID="ego", depart="now", departPos="40", departSpeed="0")
                ls.vehicle.setSpeedMode(f"e{k}", 0)
        ls.simulationStep()
        origins = [tile_origin(FOUR_WAY, k, n) for k in range(n)]
        move = step = read = 0.0
        for s in range(args.steps):
            t0 = time.process_time()
            if args.keep_route != "none":
                for k, (ox, oy) in enumerate(origins):
                    ls.vehicle.moveToXY(
                        f"e{k}", "", -1, ox + 1.75, oy - 50 + 0.01 * s, 0.0, keepRoute=int(args.keep_route)
                    )
                    ls.vehicle.setSpeed(f"e{k}", 0.1)
            t1 = time.process_time()
            ls.simulationStep()
            t2 = time.process_time()
            ls.vehicle.getAllSubscriptionResults()
            move, step, read = move + t1 - t0, step + t2 - t1, read + time.process_time() - t2
        print(f"tiles {n}, keepRoute {args.keep_route}, SUMO args {sumo_args}: moves {move / args.steps * 1e3:.3f} ms, "
              f"step {step / args.steps * 1e3:.3f} ms, subscriptions {read / args.steps * 1e3:.3f} ms (CPU, per step; "
              f"{ls.vehicle.getIDCount()} vehicles)")  # fmt: skip
    finally:
        ls.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
