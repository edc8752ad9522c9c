"""The longer fuzz campaign: ``python bench/fuzz_campaign.py [--inputs N] [--seed S]``.

Feeds N hostile datagrams of every kind (random bytes, truncated, oversized, bad CRC, hostile payloads, wrong
lengths, unknown ids, MAVLink 1) to a live service and a live emulator at their sockets' entry point, a good
state sample after each one to the service, and prints the count of inputs and of crashes (an exception out of
a callback, a non-finite value reaching the controller or the plant, or an input neither decoded nor counted).
Exit status 0 when there were none.
"""

from __future__ import annotations

import argparse
import random
import sys
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv: list[str] | None = None) -> int:
    from offboard.config import load_config
    from offboard.configtools import REPO_ROOT
    from offboard.service.runner import controller_factory
    from tests.reliability.hostile import KINDS, EmulatorTarget, ServiceTarget, hostile_input

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--inputs", type=int, default=20000, help="hostile inputs per target (default 20000)")
    ap.add_argument("--seed", type=int, default=1, help="campaign seed (default 1)")
    args = ap.parse_args(argv)
    rng = random.Random(args.seed)
    service = ServiceTarget(controller_factory(load_config(REPO_ROOT / "configs" / "paper.yaml")))
    emulator = EmulatorTarget()
    kinds: Counter[str] = Counter()
    failures: Counter[str] = Counter()
    examples: list[str] = []
    t0 = time.perf_counter()
    try:
        for i in range(args.inputs):
            kind = KINDS[i % len(KINDS)]
            kinds[kind] += 1
            for name, target, src in (("service", service, service.vehicle), ("emulator", emulator, (1, 191))):
                data = hostile_input(kind, rng, src, service.t_usec + 5000)
                verdicts = [target.check(data)]
                if target is service:
                    verdicts.append(service.check(service.good_odometry()))
                for v in verdicts:
                    for what, n in (("crash", len(v.crashed)), ("non-finite", len(v.non_finite)),
                                    ("uncounted", v.uncounted)):
                        if n:
                            failures[f"{name}.{what}"] += n
                            if len(examples) < 10:
                                examples.append(f"{name} {kind} {what}: {data[:64].hex()} "
                                                f"{v.crashed or v.non_finite}")
            if (i + 1) % 5000 == 0:
                print(f"  {i + 1} inputs per target, {sum(failures.values())} failures, "
                      f"{time.perf_counter() - t0:.0f} s", flush=True)
        svc_stats = dict(vars(service.link.stats))
        emu_counters = emulator.emu.counters()
        controller_calls = sum(c.calls for c in service.checking)
    finally:
        service.close()
        emulator.close()
    total = 2 * args.inputs
    print(f"fuzz campaign (seed {args.seed}): {total} hostile inputs ({args.inputs} to the service, "
          f"{args.inputs} to the emulator; {dict(kinds)} each), {args.inputs} good samples interleaved, "
          f"{time.perf_counter() - t0:.1f} s")
    print(f"  crashes: {failures['service.crash'] + failures['emulator.crash']}; non-finite values reaching the "
          f"controller or plant: {failures['service.non-finite'] + failures['emulator.non-finite']}; "
          f"uncounted inputs: {failures['service.uncounted'] + failures['emulator.uncounted']}")
    print(f"  service link: {svc_stats}; controller steps {controller_calls}")
    print("  emulator: " + ", ".join(f"{k} {v}" for k, v in sorted(emu_counters.items())
                                     if k.startswith(("link.rx", "rx_bad", "rx_other", "rx_error", "rx_setpoints"))))
    for e in examples:
        print(f"  FAIL {e}")
    return 0 if not failures else 1


if __name__ == "__main__":
    sys.exit(main())
