"""The example designs of spec/examples/ (issue 10): each is `pecgen new`'s output for its four
numbers, untouched, and each passes `pecgen build`: verification, the timing audit, the
firmware in the loop and every scenario's acceptance."""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from codegen.spec.parse import load_spec
from codegen.targets.backends import firmware_of
from pecgen.cli import main

EXAMPLES = sorted((Path(__file__).resolve().parent.parent / "spec" / "examples").glob("*.yaml"))


def test_the_examples_span_the_voltage_range():
    specs = [load_spec(p) for p in EXAMPLES]
    assert len(specs) >= 3
    assert min(s.converter.V_in for s in specs) <= 3.3 and max(s.converter.V_o_ref for s in specs) >= 400


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_an_example_is_what_pecgen_new_writes_for_its_four_numbers(path, tmp_path, capsys):
    """Only the converter's V_in, V_o, power and the sampling were chosen; everything else
    is derived (a hand edit would show here)."""
    m = re.search(r"from V_in = (\S+) V, V_o = (\S+) V,\n# P = (\S+) W and f_sw? = (\S+) kHz( on target (\w+))?\.",
                  path.read_text())
    assert m, "the header names the four numbers"
    out = tmp_path / path.name
    target = ["--target", m[6]] if m[6] else []
    assert main(["new", "--vin", m[1] + "V", "--vout", m[2] + "V", "--power", m[3] + "W", "--fsw", m[4] + "kHz",
                 "--name", path.stem, "-o", str(out), *target]) == 0
    capsys.readouterr()
    assert out.read_text() == path.read_text()


@pytest.mark.slow
@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_an_example_builds_with_pass(path, tmp_path, capsys):
    rc = main(["build", str(path), "-o", str(tmp_path / "build"), "--generated", str(tmp_path / "gen"),
               "--vectors", "20000", "--json"])
    out = json.loads(capsys.readouterr().out)
    firmware = {"firmware_in_loop": True} if firmware_of(load_spec(path)) is not None else {}   # cla: none yet
    assert out["checks"] == {"verification": True, "timing_audit": True, **firmware, "closed_loop": True}, out["failing"]
    assert rc == 0 and out["passed"]
    # the report gives the PI baseline's loop at every load of the envelope
    report = (tmp_path / "build" / "report.md").read_text()
    assert "PI baseline: designed for" in report and "| R (ohm) | closed loop | crossover (Hz) |" in report
    assert sum(line.startswith("| ") and ("| stable |" in line or "| **unstable** |" in line)
               for line in report.splitlines()) >= 7


@pytest.mark.slow
def test_a_design_whose_pi_baseline_cannot_be_tuned_still_gets_its_mpc_verdict(tmp_path):
    """The PI is the report's baseline only: where no PI (k_p, k_i >= 0) gives the spec's
    crossover and margin, the report says why and simulates the MPC alone (it stopped the
    build with an error)."""
    import yaml

    from codegen.errors import PecgenError
    from codegen.spec.parse import parse_spec
    from pecgen.report import simulation_section
    from sim.tuning import tune_pi
    path = EXAMPLES[0]
    data = yaml.safe_load(path.read_text())
    data["baseline_pi"] = {"crossover": "1 Hz", "phase_margin": "45 deg"}
    spec = parse_spec(data, path.stem, path.read_bytes(), str(path.parent))
    with pytest.raises(PecgenError, match="baseline_pi"):
        tune_pi(spec)
    lines, results = simulation_section(spec, tmp_path)
    assert any(ln.startswith("No PI baseline: baseline_pi:") for ln in lines)
    assert all([m["controller"] for m in runs] == ["mpc"] for runs in results.values())
    assert not any(ln.startswith("MPC / PI") for ln in lines)
