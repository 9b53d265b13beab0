"""The CLI as users and CI scripts call it."""
import csv
import json
import subprocess
import sys

from pecgen.cli import main

from .conftest import ROOT, SPEC


def _json(capsys, argv):
    rc = main(argv)
    return rc, json.loads(capsys.readouterr().out)


def test_check_json(capsys):
    rc, out = _json(capsys, ["check", str(SPEC), "--json"])
    assert rc == 0
    assert abs(out["d_ss_nominal"] - 0.499875) < 1e-6
    assert abs(out["ccm_dcm_boundary_load_ohm"] - 96.0) < 1e-6
    assert out["cycle_budget_per_period"] == 333


def test_verify_json_keys(capsys):
    rc, out = _json(capsys, ["verify", str(SPEC), "--vectors", "3000", "--json"])
    assert rc == 0
    for key in ("vectors", "mismatch_vs_emulator", "mismatch_vs_float", "near_ties_vs_float", "max_abs_error"):
        assert key in out
    assert out["vectors"] == 3000


def test_vectors_csv_and_header(tmp_path, capsys):
    out = tmp_path / "v.csv"
    assert main(["vectors", str(SPEC), "-n", "40", "-o", str(out)]) == 0
    rows = list(csv.reader(out.open()))
    assert len(rows) == 41
    for col in ("i_L", "v_C", "v_in", "u", "d", "i_L_pred", "v_C_pred"):
        assert col in rows[0]
    assert (tmp_path / "v.h").read_text().count("INT32_C(") > 40


def test_generate_dump_ir(tmp_path, capsys):
    assert main(["generate", str(SPEC), "-o", str(tmp_path), "--dump-ir"]) == 0
    assert list(tmp_path.iterdir()) == []          # the IR instead of the C: nothing written
    text = capsys.readouterr().out
    assert "loop variable d over 10 duties" in text and "Q" in text


def test_build_writes_report(tmp_path):
    res = subprocess.run([sys.executable, "-m", "pecgen", "build", str(SPEC), "--vectors", "2000", "--no-simulate", "-o",
                          str(tmp_path), "--json"], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode in (0, 1), res.stderr
    assert (res.returncode == 0) == json.loads(res.stdout)["passed"]
    out = json.loads(res.stdout)
    report = (tmp_path / "report.md").read_text()
    assert out["checks"]["verification"] and "Q formats" in report and "mismatching vectors" in report
    assert out["passed"] == all(out["checks"].values()) and "timing_audit" in out["checks"]
    assert "Timing and memory audit" in report and (tmp_path / "audit.json").exists()
    assert ("**PASS**" in report) == out["passed"]
    # a failing check says why: the shipped ISR is over its budget, by the audit's own figures
    isr = out["audit"]["functions"]["pmlkboostevm_isr"]
    assert not out["checks"]["timing_audit"] and set(out["reasons"]) == set(out["failing"])
    # without a closed-loop run nothing shows that the C regulates: never a PASS
    assert out["checks"]["closed_loop"] is False and "not run (--no-simulate)" in out["reasons"]["closed_loop"]
    assert f"pmlkboostevm_isr {isr['cycles']:,.0f} / {isr['budget_cycles']:,.0f} cycles" in out["reasons"]["timing_audit"]
    assert out["reasons"]["timing_audit"] in report


COMMANDS = ("targets", "new", "check", "generate", "verify", "vectors", "simulate", "netlist", "train", "identifiability", "audit",
            "build", "sweep", "explore")


def test_help_lists_every_command_and_each_has_its_own_help():
    from pecgen.cli import parser
    subparsers = next(a for a in parser()._actions if a.dest == "command")
    assert set(subparsers.choices) == set(COMMANDS)
    res = subprocess.run([sys.executable, "-m", "pecgen", "--help"], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0
    for cmd in COMMANDS:
        assert cmd in res.stdout
        sub = subprocess.run([sys.executable, "-m", "pecgen", cmd, "--help"], capture_output=True, text=True, cwd=ROOT)
        assert sub.returncode == 0 and "--json" in sub.stdout and "spec" in sub.stdout, cmd


def test_python_m_codegen_is_the_same_cli():
    res = subprocess.run([sys.executable, "-m", "codegen", "check", str(SPEC), "--json"], capture_output=True,
                         text=True, cwd=ROOT)
    assert res.returncode == 0 and json.loads(res.stdout)["cycle_budget_per_period"] == 333
