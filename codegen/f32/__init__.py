"""IEEE float32, the F28379D's CLA and FPU32 + TMU: the second number format (issue 38).

``float32.py`` lowers each operation of the table; ``ranges.py`` proves every node's interval,
its round-off bound and that nothing overflows, divides by zero or turns NaN inside the
envelope. The emulator and the printer are the format-generic ones (codegen.core.emulator,
codegen.emit.printer), asking the graph's format."""
