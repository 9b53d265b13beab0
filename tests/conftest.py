from pathlib import Path

import pytest

from codegen.pipeline import compile_spec
from codegen.spec import load_spec

ROOT = Path(__file__).resolve().parent.parent
SPEC = ROOT / "spec" / "pmlkboostevm.yaml"


@pytest.fixture(scope="session")
def spec():
    return load_spec(SPEC)


@pytest.fixture(scope="session")
def comp(spec):
    return compile_spec(spec)
