"""A stand-in DEM engine for the campaign tests: an analytic response with seeded noise.

Usage: ``python fake_dem.py INPUT LOG``.  INPUT holds ``key = value`` lines (written by
``fake_engine.FakeTest``).  The response is

    y = c0 + ca a + cb b + cc c + cd d + caa a^2 + cab a b + N(0, noise_sd)   (noise seeded)
        [+ N(0, rough_sd) fixed per parameter set] [+ N(0, packing_sd) fixed per seed]

(the noise is drawn from the run seed and ``noise_set``: each set is an independent realisation)

written to ``fake_result.txt``.  A run fails (``ERROR:`` line, exit 1) when the seeded
uniform draw is below ``fail_rate``.  Each invocation appends its run folder name to the
file named by ``$FAKE_DEM_COUNTER`` (the tests count engine invocations with it).
Faults without a parameter (so run ids stay those of the golden campaigns):
``$FAKE_DEM_BROKEN`` set makes every run fail at once (a broken installation);
``$FAKE_DEM_SLEEP=S`` makes every run last S seconds more (runs in flight for the concurrency tests);
``$FAKE_DEM_NONFINITE=RATE`` writes ``inf`` or ``nan`` as the response when a third seeded
draw is below RATE (the first two draws, and so every other result, are unchanged).
Standard library only, so a run costs one Python start-up.
"""
import os
import random
import sys
import time

inp, logname = sys.argv[1], sys.argv[2]
p = {}
with open(inp) as fh:
    for line in fh:
        if "=" in line:
            k, v = line.split("=", 1)
            p[k.strip()] = float(v)
counter = os.environ.get("FAKE_DEM_COUNTER")
if counter:
    with open(counter, "a") as fh:
        fh.write(os.path.basename(os.getcwd()) + "\n")
if os.environ.get("FAKE_DEM_BROKEN"):
    with open(logname, "w") as log:
        log.write("ERROR: fake engine broken ($FAKE_DEM_BROKEN)\n")
    sys.exit(1)
if p.get("sleep_s", 0) > 0:
    time.sleep(p["sleep_s"])
if os.environ.get("FAKE_DEM_SLEEP"):
    time.sleep(float(os.environ["FAKE_DEM_SLEEP"]))
# noise_set 0 draws from the run seed alone; another set shifts the stream (independent draws)
rng = random.Random(int(p["seed"]) + int(p.get("noise_set", 0)) * 2**32)
fail_draw = rng.random()
noise = rng.gauss(0.0, 1.0) * p["noise_sd"]
if p.get("packing_sd", 0) > 0 or p.get("rough_sd", 0) > 0:
    # keyed by the factor values: the roughness is the parameter set's own (every seed gets it), and with
    # shared packings the seed's own noise differs between points while the packing offset is the seed's
    where = repr((tuple(round(p[k], 9) for k in ("a", "b", "c", "d")), p.get("noise_set", 0)))
    rough = random.Random("rough" + where).gauss(0.0, 1.0) * p.get("rough_sd", 0.0)
    if p.get("packing_sd", 0) > 0:
        own = random.Random(where + repr(int(p["seed"]))).gauss(0.0, 1.0) * p["noise_sd"]
        noise = own + rng.gauss(0.0, 1.0) * p["packing_sd"]
    noise += rough
with open(logname, "w") as log:
    log.write("fake_dem 1.0\n")
    if fail_draw < p.get("fail_rate", 0.0):
        log.write("ERROR: fake engine fault (seeded)\n")
        sys.exit(1)
    a, b, c, d = p["a"], p["b"], p["c"], p["d"]
    y = (p["c0"] + p["ca"] * a + p["cb"] * b + p["cc"] * c + p["cd"] * d + p["caa"] * a * a
         + p["cab"] * a * b + noise)
    if rng.random() < float(os.environ.get("FAKE_DEM_NONFINITE", "0")):
        y = float("inf") if rng.random() < 0.5 else float("nan")
    with open("fake_result.txt", "w") as out:
        out.write(f"{y!r}\n")
    log.write(f"y = {y!r}\n")
