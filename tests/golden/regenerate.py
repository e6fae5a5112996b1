"""Regenerate the golden rendered-template files (run deliberately, never from a test)."""
from pathlib import Path
import shutil
import tempfile

from barleydem import scenario
from barleydem.virtual import get_test
from barleydem.virtual.repose import packing_params

HERE = Path(__file__).parent

with tempfile.TemporaryDirectory() as d:
    sc = scenario.load("quick-rigid")
    name = get_test("repose").write_inputs(sc.params, 1, Path(d))
    shutil.copy(Path(d) / name, HERE / "repose_quick-rigid_seed1.liggghts")
    name = get_test("repose-packing").write_inputs(packing_params(sc.params), 1, Path(d))
    shutil.copy(Path(d) / name, HERE / "repose-packing_quick-rigid_seed1.liggghts")
    shutil.copy(Path(d) / "stem3.txt", HERE / "repose_quick-rigid_stem3.txt")
print("golden files written to", HERE)
