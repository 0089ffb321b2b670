"""cosim: FMI 2.0 co-simulation of Lagrangian systems with unilateral constraints, impacts,
persistent contact and accumulations of impacts.

Layers: the nonsmooth kernel and FMI frame in C (``plant_src/common``),
the build (:mod:`cosim.build`), FMU components (:mod:`cosim.fmu`), event-located stepping
(:mod:`cosim.master`), results (:mod:`cosim.results`) and the command line (:mod:`cosim.cli`).
"""
__version__ = "0.1.0"
