"""The command line's contract (issue: reliability): every bad argument, on every command,
gets exit 2 and one line naming the argument and the fix (one JSON object with --json), no
traceback, and nothing written."""
import json
import shutil

import pytest

from pecgen.cli import json_safe, main

from .conftest import SPEC

COMMANDS_WITH = {          # command -> options it takes that have a contract
    "check": [], "generate": ["-o"], "verify": ["--vectors"], "vectors": ["-n", "-o"],
    "simulate": ["--duty", "--plot"], "netlist": ["--duty", "--load-ohm", "--periods", "-o"],
    "train": ["--samples", "--epochs", "-o"], "audit": ["--target"], "build": ["--vectors", "-o"],
    "identifiability": ["--windows", "--plot"], "sweep": ["--samples", "--workers", "-o"],
    "explore": ["--workers", "-o"],
}
BAD_VALUES = {"--vectors": ["0", "-5", "abc", "100000000"], "-n": ["0", "-5", "1.5", "5000000"],
              "--samples": ["0", "-3", "1000000000"], "--epochs": ["0", "x"], "--periods": ["0", "-1"], "--duty": ["2", "-0.1", "half"],
              "--load-ohm": ["0", "-5", "inf", "x"], "--target": ["arm"], "--windows": ["0", "16,x", "1"],
              "--workers": ["0", "x", "1000"]}


def _cases(tmp_path):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    a_dir = tmp_path / "a_dir"
    a_dir.mkdir()
    cases = []
    for cmd, options in COMMANDS_WITH.items():
        base = [cmd, str(SPEC)] + (["--scenario", "steady_12ohm"] if cmd == "simulate" else []) + \
               (["-o", str(tmp_path / "v.csv")] if cmd == "vectors" else []) + \
               (["--vary", "f_s=100kHz:200kHz:2"] if cmd == "explore" else [])
        cases.append((cmd, [str(tmp_path) if x == str(SPEC) else x for x in base], "is a folder"))   # a folder as the spec
        cases.append((cmd, [str(tmp_path / "absent.yaml") if x == str(SPEC) else x for x in base], "not found"))
        cases.append((cmd, base + ["--no-such-option"], "unrecognized"))
        for opt in options:
            for bad in BAD_VALUES.get(opt, []):
                cases.append((cmd, base + [opt, bad], opt))
        if "-o" in options:
            wrong = a_dir if cmd in ("vectors", "netlist") else a_file           # a folder where a file is meant
            args = [x for x in base if x not in ("-o", str(tmp_path / "v.csv"))]
            cases.append((cmd, args + ["-o", str(wrong)], "--output"))
        if "--plot" in options:
            cases.append((cmd, base + ["--plot", str(a_dir)], "--plot"))
    cases.append(("generate", ["generate", str(SPEC), "--dump-ir", str(a_dir)], "--dump-ir"))
    cases.append(("simulate", ["simulate", str(SPEC), "--scenario", "nope"], "--scenario"))
    cases.append(("simulate", ["simulate", str(SPEC), "--scenario", "steady_12ohm", "--controller", "mpcx"],
                  "--controller"))
    cases.append(("simulate", ["simulate", str(SPEC), "--scenario", "steady_12ohm", "--controller", "open-loop"],
                  "--duty"))
    cases.append(("simulate", ["simulate", str(SPEC)], "--scenario"))
    cases.append(("simulate", ["simulate", str(SPEC), "--scenario", "steady_12ohm", "--duty", "0.5"], "--duty"))
    sweep = ["sweep", str(SPEC), "-o", str(tmp_path / "sw")]
    cases += [("sweep", sweep + ["--scenarios", "nope"], "--scenario"),
              ("sweep", sweep + ["--controller", "pix"], "--controller"),
              ("sweep", sweep + ["--scheduler", "tcp://127.0.0.1:1", "--workers", "2"], "--workers"),
              ("sweep", sweep + ["--sampler", "halton"], "--sampler"),
              ("simulate", ["simulate", str(SPEC), "--scenario", "steady_12ohm", "--sample", "-1"], "--sample"),
              ("simulate", ["simulate", str(SPEC), "--scenario", "steady_12ohm", "--sample", "100000"], "--sample"),
              ("simulate", ["simulate", str(SPEC), "--scenario", "steady_12ohm", "--seed", "3"], "--seed")]
    explore = ["explore", str(SPEC), "-o", str(tmp_path / "ex")]
    cases += [("explore", explore, "--vary"),
              ("explore", explore + ["--vary", "f_s"], "--vary"),
              ("explore", explore + ["--vary", "fs=1:2"], "--vary"),
              ("explore", explore + ["--vary", "f_s=600kHz:200kHz"], "--vary"),
              ("explore", explore + ["--vary", "f_s=1A:2A"], "--vary sampling.f_s"),
              ("explore", explore + ["--vary", "target=arm"], "--vary"),
              ("explore", explore + ["--vary", "M=2:4", "--vary", "controller.M=3:5"], "--vary")]
    return cases


def _snapshot(root):
    return sorted((p.relative_to(root).as_posix(), p.stat().st_size) for p in root.rglob("*"))


def test_bad_argument_sweep_over_every_command(tmp_path, capsys):
    cases = _cases(tmp_path)
    before = _snapshot(tmp_path)
    for cmd, argv, phrase in cases:
        for as_json in (False, True):
            rc = main(argv + (["--json"] if as_json else []))
            out, err = capsys.readouterr()
            assert rc == 2, (argv, out, err)
            assert "Traceback" not in out + err
            if as_json:
                obj = json.loads(out)
                assert set(obj) == {"error", "field", "fix"} and obj["error"] and obj["fix"], (argv, obj)
                assert err == ""
            else:
                lines = err.strip().splitlines()
                assert len(lines) == 1 and lines[0].startswith("pecgen: error: "), (argv, err)
                assert phrase in lines[0] and "fix:" in lines[0], (argv, lines[0])
                assert out == ""
        assert _snapshot(tmp_path) == before, argv                     # nothing written
    print(f"{len(cases)} bad-argument cases, each plain and --json")
    assert len(cases) >= 60


def test_undefined_metrics_are_null_in_json():
    assert json_safe({"a": float("nan"), "b": [1.0, float("inf")], "c": {"d": -float("inf")}}) == \
        {"a": None, "b": [1.0, None], "c": {"d": None}}


def test_a_corrupted_model_is_one_line_with_a_fix_and_mpc_nominal_runs_without_it(tmp_path, capsys):
    spec = tmp_path / "pmlkboostevm.yaml"
    shutil.copy(SPEC, spec)
    (tmp_path / "pmlkboostevm.pinn.onnx").write_bytes(b"\x08\x07garbage" * 10)
    assert main(["generate", str(spec), "-o", str(tmp_path / "gen")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a valid ONNX model" in err[0] and "fix: retrain" in err[0]
    assert not (tmp_path / "gen").exists()
    assert main(["build", str(spec), "-o", str(tmp_path / "b"), "--no-simulate", "--vectors", "100"]) == 2
    capsys.readouterr()
    assert not (tmp_path / "b").exists()                                   # no empty output folder
    assert main(["simulate", str(spec), "--scenario", "steady_12ohm", "--controller", "mpc-nominal", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["controller"] == "mpc-nominal"


def test_netlist_json_without_output_is_json(capsys):
    assert main(["netlist", str(SPEC), "--json"]) == 0
    text = json.loads(capsys.readouterr().out)["netlist_text"]
    assert ".tran" in text.lower() and text.strip().lower().endswith(".end")


def _hashes(root):
    import hashlib
    return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_generate_refuses_a_folder_where_a_file_goes_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "gen"
    assert main(["generate", str(SPEC), "-o", str(out)]) == 0
    before = _hashes(out)
    (out / "pmlkboostevm.c").unlink()
    (out / "pmlkboostevm.c").mkdir()                  # an output file replaced by a folder
    assert main(["generate", str(SPEC), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is a folder where pecgen writes a file" in err[0]
    after = _hashes(out)
    assert after == {k: v for k, v in before.items() if k != "pmlkboostevm.c"}   # nothing overwritten
    assert not list(tmp_path.glob(".gen.partial-*"))


def test_an_output_folder_that_cannot_be_written_names_it_not_the_staging_folder(capsys):
    """/proc takes no new folders: the error names the -o folder, not pecgen's hidden stage
    beside it (it read "/proc/.x.partial-6477: No such file or directory")."""
    assert main(["generate", str(SPEC), "-o", "/proc/pecgen-out"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pecgen: error: /proc/pecgen-out: cannot write there")
    assert "partial" not in err[0]
    # a file in /proc: the stage beside it lands on another file system, and the move fails
    assert main(["vectors", str(SPEC), "-n", "5", "-o", "/proc/pecgen-vectors.csv"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pecgen: error: /proc: cannot write there") and "partial" not in err[0]


@pytest.mark.slow
def test_an_interrupted_build_leaves_the_previous_output_intact(tmp_path):
    """SIGINT at a random moment, 20 times: the build folder and generated/ are always the
    previous complete output, and no temporary folder is left."""
    import os
    import random
    import signal
    import subprocess
    import sys
    import time
    out = tmp_path / "build"
    cmd = [sys.executable, "-m", "pecgen", "build", str(SPEC), "--no-simulate", "--vectors", "3000", "-o", str(out)]
    first = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True)
    assert first.returncode in (0, 1), first.stderr
    ref_build, ref_gen = _hashes(out), _hashes(tmp_path / "generated")
    rng = random.Random(3)
    outcomes = []
    for _ in range(20):
        p = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        time.sleep(rng.uniform(0.3, 4.0))
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=120)
        outcomes.append(p.returncode)
        # 130: pecgen caught the interrupt; 0/1: it had finished; -2: SIGINT landed while the
        # interpreter was shutting down after a finished build (Python's default handler)
        assert p.returncode in (0, 1, 130, -signal.SIGINT), err
        assert "Traceback" not in err
        assert _hashes(out) == ref_build and _hashes(tmp_path / "generated") == ref_gen
        assert not [q for q in tmp_path.rglob("*.partial-*")], os.listdir(tmp_path)
    assert 130 in outcomes                         # some trials really were interrupted mid-build


def test_an_interrupt_inside_a_c_extension_is_an_interrupt(monkeypatch, capsys):
    """CasADi's SWIG layer turns Ctrl-C into SystemError(...) from KeyboardInterrupt."""
    import pecgen.cli as cli

    def boom(a):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise SystemError("returned a result with an exception set") from exc
    parser = cli.parser
    monkeypatch.setattr(cli, "parser", lambda: _with(parser(), boom))
    assert cli.main(["check", str(SPEC)]) == 130
    assert capsys.readouterr().err.strip() == "pecgen: interrupted"


def test_an_interrupt_lost_in_a_callback_is_delivered_again(monkeypatch, capsys):
    """A Ctrl-C that lands where Python cannot raise it (a __del__, the import machinery's
    weakref callbacks) was printed as "Exception ignored in ... Traceback" and lost, and the
    build ran on: main() delivers it again, exits 130 and prints no traceback."""
    import signal
    import time

    import pecgen.cli as cli

    class Dropped:
        def __del__(self):
            cli._on_sigint(signal.SIGINT, None)      # the handler, run inside a destructor

    def work(a):
        Dropped()
        for _ in range(200):                         # the rest of the build: 2 s
            time.sleep(0.01)
        return 0
    parser = cli.parser
    monkeypatch.setattr(cli, "parser", lambda: _with(parser(), work))
    previous = signal.getsignal(signal.SIGINT)
    try:
        t0 = time.perf_counter()
        assert cli.main(["check", str(SPEC)]) == 130
        assert time.perf_counter() - t0 < 1.0
    finally:
        signal.signal(signal.SIGINT, previous)
    err = capsys.readouterr().err
    assert err.strip() == "pecgen: interrupted" and "Traceback" not in err


def _with(p, fn):
    sub = next(a for a in p._actions if a.dest == "command")
    sub.choices["check"].set_defaults(fn=fn)
    return p



def test_an_unchained_error_after_ctrl_c_is_an_interrupt(monkeypatch, capsys):
    """A real SIGINT, which the "extension" swallows and turns into an exception with no
    link to it (as a SWIG overload check can): main() exits 130, no traceback."""
    import os
    import signal

    import pecgen.cli as cli

    def boom(a):
        swallowed = False
        try:
            os.kill(os.getpid(), signal.SIGINT)
        except KeyboardInterrupt:               # the C code clears the error ...
            swallowed = True
        if swallowed:                           # ... and raises its own, with no context
            raise TypeError("Wrong number or type of arguments for overloaded function")
    previous = signal.getsignal(signal.SIGINT)
    parser = cli.parser
    monkeypatch.setattr(cli, "parser", lambda: _with(parser(), boom))
    try:
        assert cli.main(["check", str(SPEC)]) == 130
    finally:
        signal.signal(signal.SIGINT, previous)
    assert capsys.readouterr().err.strip() == "pecgen: interrupted"


@pytest.mark.parametrize("flag,value,unit", [("--power", "-150W", "W"), ("--vin", "-5V", "V"),
                                             ("--fsw", "-.5MHz", "Hz")])
def test_a_negative_quantity_is_refused_for_what_it_is(flag, value, unit, capsys, tmp_path):
    """`--power -150W` gave argparse's "expected one argument", and `--power=-150W` an example
    in volts (issue 42)."""
    args = {"--vin": "5V", "--vout": "20V", "--power": "60W", "--fsw": "250kHz"}
    args[flag] = value
    argv = ["new", *[x for k, v in args.items() for x in (k, v)], "-o", str(tmp_path / "x.yaml"), "--json"]
    assert main(argv) == 2
    err = json.loads(capsys.readouterr().out)
    assert err["field"] == flag and f"{unit} is not positive" in err["error"]
    assert "expected one argument" not in err["error"]
    assert err["fix"].endswith(("e.g. 10W", "e.g. 5V", "e.g. 100kHz")) and ("5V" in err["fix"]) == (unit == "V")
