"""``python -m codegen``: the same command line as ``pecgen`` (DESIGN §6). This entry point
is the one file under codegen/ that reaches the application layer above it; no module
imports it."""
from pecgen.cli import entry

entry()
