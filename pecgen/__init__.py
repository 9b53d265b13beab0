"""pecgen's application layer: the command line, ``pecgen build`` and its report.

The layers, arrows pointing down only (a test checks it):

    pecgen/   the CLI, build, report
    sim/, pinn/   the switching-level simulator and closed loop; the PINN's training
    codegen/  the compiler: spec, sympy model, IR and passes, C, emulator, verification
"""
from codegen import __version__

__all__ = ["__version__"]
