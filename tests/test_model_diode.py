"""controller.model_diode: the diode's drop and the switches' resistances in the controller's
model (docs/simulation.md), for designs where V_F is a large share of V_in."""
import json

import pytest

from codegen.pipeline import compile_spec
from pecgen.cli import main

from .conftest import SPEC, edited_spec


def test_off_by_default_and_the_shipped_c_is_the_papers():
    from codegen.spec.parse import load_spec
    spec = load_spec(SPEC)
    assert not spec.controller.model_diode
    assert "b_off" not in compile_spec(spec, with_pinn=False).files[f"{spec.name}.c"]


def test_on_the_model_carries_v_f_and_stays_bit_exact():
    from codegen.check.verify import verify
    spec = edited_spec(controller__model_diode=True)
    comp = compile_spec(spec, with_pinn=False)
    c = comp.files[f"{spec.name}.c"]
    assert "b_off" in c and "V_in - V_F" in c
    res = verify(comp, n=4000)
    assert res["passed"] and res["mismatch_vs_emulator"] == 0 and res["bound_violations"] == 0


@pytest.mark.parametrize("vin, written", [("3.3V", True), ("12V", False)])
def test_pecgen_new_writes_it_where_v_f_is_a_large_share(vin, written, tmp_path, capsys):
    out = tmp_path / "d.yaml"
    assert main(["new", "--vin", vin, "--vout", "24V" if vin == "12V" else "5V", "--power", "10W", "--fsw", "50kHz",
                 "-o", str(out), "--json"]) == 0
    capsys.readouterr()
    assert ("model_diode: true" in out.read_text()) is written


@pytest.mark.slow
def test_the_3v3_to_5v_500khz_design_starts_up_with_it_and_not_without(tmp_path, capsys):
    """Issue 39's case: `pecgen new` at 3.3 V -> 5 V, 10 W, 500 kHz. Without the diode's drop in
    the model the MPC's start-up stops about 0.9 V short; with it, it settles."""
    out = tmp_path / "b.yaml"
    assert main(["new", "--vin", "3.3V", "--vout", "5V", "--power", "10W", "--fsw", "500kHz", "-o", str(out)]) == 0
    capsys.readouterr()
    text = out.read_text()
    assert "model_diode: true" in text
    runs = {}
    for name, body in (("with", text), ("without", text.replace("model_diode: true", "model_diode: false"))):
        p = tmp_path / f"{name}.yaml"
        p.write_text(body)
        assert main(["simulate", str(p), "--scenario", "startup", "--controller", "mpc-nominal", "--json"]) == 0
        runs[name] = json.loads(capsys.readouterr().out)
    assert runs["with"]["settled"] and runs["with"]["steady_state_error_v"] < 0.05
    assert not runs["without"]["settled"] and runs["without"]["steady_state_error_v"] > 0.5
