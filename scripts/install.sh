#!/usr/bin/env bash
# Install everything barleydem needs on a fresh Debian machine (idempotent):
#   LIGGGHTS  - Debian package `liggghts` (no recommends: they pull in ParaView and a desktop)
#   LAMMPS    - PyPI `lammps` (22 Jul 2025, with BPM and GRANULAR) + `mpich`
#   barleydem - this package, editable, with its test extras
# Says clearly what it could not do, and exits non-zero if anything is missing at the end.
set -u
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
problems=()

if command -v liggghts >/dev/null 2>&1; then
    echo "install: LIGGGHTS present: $(command -v liggghts)"
elif [ "$(id -u)" -eq 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "install: installing LIGGGHTS from the Debian package 'liggghts'"
    apt-get update -q >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends liggghts \
        || problems+=("apt-get install liggghts failed")
else
    problems+=("LIGGGHTS is missing and this user cannot install it (not root or no apt-get): run 'sudo apt-get install --no-install-recommends liggghts'")
fi

echo "install: Python package with engines and test extras (pip install -e '.[engines,test]')"
"$PY" -m pip install -q -e ".[engines,test]" || problems+=("pip install of barleydem (with lammps, mpich) failed")

# verify what the tests need
if command -v liggghts >/dev/null 2>&1; then
    echo "install: $(echo | liggghts -log none 2>&1 | grep -m1 -o 'LIGGGHTS-PUBLIC [0-9.]*')"
fi
if "$PY" -c "import barleydem" 2>/dev/null; then
    # asked through barleydem's own engine: it runs the binary the way the runs will (library path)
    if lmp=$("$PY" -c "from barleydem.engines import get_engine; e = get_engine('lammps'); \
assert e.has_style('bpm/rotational'); print(e.executable(), '(' + e.version() + ')')" 2>/dev/null); then
        echo "install: LAMMPS with BPM: $lmp"
    else
        problems+=("LAMMPS executable with bond_style bpm/rotational not found after 'pip install lammps mpich'")
    fi
fi

if [ ${#problems[@]} -gt 0 ]; then
    printf 'install: NOT DONE: %s\n' "${problems[@]}" >&2
    exit 1
fi
echo "install: done"
