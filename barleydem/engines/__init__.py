"""DEM engines run as subprocesses: LIGGGHTS (repose) and LAMMPS (bend)."""
from .base import (Engine, EngineError, EngineFailed, EngineNotFound, EngineRun, EngineTimeout,
                   LostAtoms)

__all__ = ["Engine", "EngineError", "EngineFailed", "EngineNotFound", "EngineRun", "EngineTimeout",
           "LostAtoms", "get_engine"]


def get_engine(name: str, executable: str = "") -> Engine:
    """The engine called ``name`` ("liggghts" or "lammps")."""
    if name == "liggghts":
        from .liggghts import Liggghts
        return Liggghts(executable)
    if name == "lammps":
        from .lammps import Lammps
        return Lammps(executable)
    raise KeyError(f"unknown engine {name!r}; known: liggghts, lammps")
