"""Cost of one 1 ms communication step of the plant FMU through FMPy, and FMPy's own cost per
step measured with a trivial FMU (tests/python/trivial_fmu.c, compiled here with cc) making the
same calls (docs/fmu.md, "Performance").

Usage: bench_fmu.py FMU [--lib LIBRARY.so] [--steps N] [--repeats R]
  --lib replaces the FMU's binaries/linux64 library (e.g. a release build of the crate).
Prints, per FMU and per kind of step (doStep alone; setReal of the inputs + doStep + getReal
of the outputs), the median and range over the repeats of the mean time per step, in us.
"""

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

HERE = os.path.dirname(os.path.abspath(__file__))
INPUTS = ["driver_torque", "v_s", "v_w", "speed_target"]


def trivial_fmu_dir(work, md):
    d = os.path.join(work, "trivial")
    os.makedirs(os.path.join(d, "binaries", "linux64"))
    so = os.path.join(d, "binaries", "linux64", "trivial.so")
    subprocess.run(["cc", "-O2", "-shared", "-fPIC", "-o", so, os.path.join(HERE, "trivial_fmu.c")], check=True)
    with open(os.path.join(d, "modelDescription.xml"), "w") as f:
        f.write(f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="2.0" modelName="trivial" guid="{md.guid}">'
                '<CoSimulation modelIdentifier="trivial"/><ModelVariables/><ModelStructure/></fmiModelDescription>\n')
    return d, "trivial"


def bench(unzipdir, ident, guid, ivr, rvr, steps, repeats):
    fmu = FMU2Slave(guid=guid, unzipDirectory=unzipdir, modelIdentifier=ident, instanceName="bench")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    h = 0.001
    k = 0
    res = {"doStep": [], "set+doStep+get": []}
    for r in range(repeats):
        # Torque to one side, then the other (as fmu/examples/step_cost.rs): bounded however long.
        inputs = [0.5 if r % 2 == 0 else -0.5, 0.0, 0.0, 100 / 3.6]
        fmu.setReal(ivr, inputs)
        for kind in res:
            t0 = time.perf_counter_ns()
            if kind == "doStep":
                for _ in range(steps):
                    fmu.doStep(k * h, h)
                    k += 1
            else:
                for _ in range(steps):
                    fmu.setReal(ivr, inputs)
                    fmu.doStep(k * h, h)
                    fmu.getReal(rvr)
                    k += 1
            res[kind].append((time.perf_counter_ns() - t0) / steps / 1000.0)
    fmu.terminate()
    fmu.freeInstance()
    return res


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("fmu")
    ap.add_argument("--lib")
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--repeats", type=int, default=7)
    a = ap.parse_args()
    md = read_model_description(a.fmu)
    ident = md.coSimulation.modelIdentifier
    var = {v.name: v for v in md.modelVariables}
    ivr = [var[n].valueReference for n in INPUTS]
    rvr = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    work = tempfile.mkdtemp()
    try:
        plant_dir = extract(a.fmu, os.path.join(work, "plant"))
        if a.lib:
            shutil.copy(a.lib, os.path.join(plant_dir, "binaries", "linux64", ident + ".so"))
        tdir, tident = trivial_fmu_dir(work, md)
        results = {
            "trivial FMU (FMPy overhead)": bench(tdir, tident, md.guid, ivr, rvr, a.steps, a.repeats),
            "plant FMU": bench(plant_dir, ident, md.guid, ivr, rvr, a.steps, a.repeats),
        }
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(f"{a.steps} steps x {a.repeats} repeats; mean us per step: median [min, max]")
    for name, res in results.items():
        for kind, v in res.items():
            print(f"{name:28s} {kind:15s} {statistics.median(v):8.2f} [{min(v):.2f}, {max(v):.2f}]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
