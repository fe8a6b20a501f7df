"""Simulate the exported plant FMU with FMPy, fed with a run's recorded inputs, and compare its
outputs with the run's signals.csv (tests/tests/fmu.rs; docs/fmu.md).

The plant of cycle k integrates [t_{k-1}, t_k] with the commands of cycle k-1 (ARCHITECTURE.md),
so before fmi2DoStep(t_{k-1}, 1 ms) the inputs are set from row k-1 (driver_torque, v_s, v_w,
speed_target: commanded in that cycle), and the outputs after it are compared with row k.

Usage: run_fmu.py FMU SIGNALS_CSV [--set NAME=VALUE]... [--rel 1e-9] [--abs 1e-12]
Prints one line per output (largest difference, bit-identical rows), exit 0 when every
output matches, 1 otherwise; 2 for bad usage.
"""

import argparse
import csv
import math
import shutil
import sys

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

INPUTS = ["driver_torque", "v_s", "v_w", "speed_target"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("fmu")
    ap.add_argument("signals")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--rel", type=float, default=1e-9)
    ap.add_argument("--abs", type=float, default=1e-12)
    a = ap.parse_args()

    problems = validate_fmu(a.fmu)
    if problems:
        print("fmpy validation:", *problems, sep="\n  ")
        return 1
    print("fmpy validation: no problems")

    with open(a.signals, newline="") as f:
        rows = list(csv.DictReader(f))
    md = read_model_description(a.fmu)
    var = {v.name: v for v in md.modelVariables}
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    missing = [o.name for o in outputs if o.name not in rows[0]]
    if missing:
        print("outputs without a signals.csv column:", ", ".join(missing))
        return 1

    unzipdir = extract(a.fmu)
    fmu = FMU2Slave(
        guid=md.guid,
        unzipDirectory=unzipdir,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="plant",
    )
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    for s in a.set:
        name, value = s.split("=", 1)
        fmu.setReal([var[name].valueReference], [float(value)])
    fmu.exitInitializationMode()

    real_out = [o for o in outputs if o.type == "Real"]
    int_out = [o for o in outputs if o.type == "Integer"]
    rvr = [o.valueReference for o in real_out]
    ivr = [o.valueReference for o in int_out]
    ivr_in = [var[n].valueReference for n in INPUTS]
    h = float(md.defaultExperiment.stepSize)
    worst = {o.name: (0.0, 0) for o in outputs}
    identical = {o.name: 0 for o in outputs}
    failures = []

    def compare(k):
        got = list(zip(real_out, fmu.getReal(rvr))) + list(zip(int_out, fmu.getInteger(ivr)))
        for o, g in got:
            want = float(rows[k][o.name])
            g = float(g)
            d = abs(g - want)
            if g == want:
                identical[o.name] += 1
            if d > worst[o.name][0] or math.isnan(d):
                worst[o.name] = (d, k)
            if not (d <= a.rel * abs(want) + a.abs):
                failures.append(f"row {k} (t = {rows[k]['t']} s): {o.name} = {g!r}, signals.csv {want!r}")

    compare(0)
    for k in range(1, len(rows)):
        prev = rows[k - 1]
        fmu.setReal(ivr_in, [float(prev[n]) for n in INPUTS])
        fmu.doStep(currentCommunicationPoint=(k - 1) * h, communicationStepSize=h)
        compare(k)

    # Any other step size is refused (fixed 1 ms communication step).
    try:
        fmu.doStep(currentCommunicationPoint=(len(rows) - 1) * h, communicationStepSize=2 * h)
        failures.append("fmi2DoStep with a 2 ms step was accepted")
    except FMICallException:
        print("fmi2DoStep with a 2 ms step: refused (fmi2Error)")
    fmu.terminate()
    fmu.freeInstance()
    shutil.rmtree(unzipdir, ignore_errors=True)

    for o in outputs:
        d, k = worst[o.name]
        print(f"{o.name}: largest difference {d:.3g} (row {k}), bit-identical in {identical[o.name]} of {len(rows)} rows")
    if failures:
        print(f"{len(failures)} values differ beyond {a.rel} relative + {a.abs} absolute; first:")
        print(*failures[:10], sep="\n  ")
        return 1
    print(f"all {len(outputs)} outputs match signals.csv over {len(rows)} rows")
    return 0


if __name__ == "__main__":
    sys.exit(main())
