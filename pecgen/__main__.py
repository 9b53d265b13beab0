import sys

try:
    from .cli import entry
except KeyboardInterrupt:           # Ctrl-C while Python is still loading pecgen: nothing was written
    print("pecgen: interrupted", file=sys.stderr)
    sys.exit(130)

entry()
