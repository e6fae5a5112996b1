"""The fake heap engine: ``python fake_heap_dem.py INPUT LOG`` writes ``heap.json`` (see fake_heap.py).

The packing draws come from the seed alone (shared packing) or from the seed and the parameters
(per run); the within-packing draws from the seed and the parameters.  Each finished invocation appends
its run folder to ``$FAKE_DEM_COUNTER`` when set (the tests count engine runs with it).
"""
import json
import os
import random
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from fake_heap_model import RESPONSES, heap  # noqa: E402

inp, logname = sys.argv[1], sys.argv[2]
p = {}
with open(inp) as fh:
    for line in fh:
        if "=" in line:
            k, v = line.split("=", 1)
            p[k.strip()] = float(v)
key = repr(sorted((k, v) for k, v in p.items() if k not in ("seed", "noise_set", "shared")))
base = int(p["seed"]) + int(p.get("noise_set", 0)) * 2**32
pack_rng = random.Random(base if p["shared"] else f"{base} {key}")
noise_rng = random.Random(f"{base} {key} within")
out = heap(p, p["seed"], p["shared"], [pack_rng.gauss(0, 1), pack_rng.gauss(0, 1)],
           [noise_rng.gauss(0, 1) for _ in RESPONSES])
with open("heap.json", "w") as fh:
    json.dump(out, fh)
with open(logname, "w") as log:
    log.write("fake_heap 1.0\n" + json.dumps(out) + "\n")
# counted once its outputs are written: a run killed in flight is rerun, and is not a run done twice
counter = os.environ.get("FAKE_DEM_COUNTER")
if counter:
    with open(counter, "a") as fh:
        fh.write(os.path.basename(os.getcwd()) + "\n")
