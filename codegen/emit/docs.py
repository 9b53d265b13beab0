"""docs/model.md, rendered from the sympy objects of :mod:`codegen.core.model` (never by hand)."""
from __future__ import annotations

from pathlib import Path

import sympy as sp

from codegen.core import model as M
from codegen.spec.schema import Spec


def _tex(e) -> str:
    return sp.latex(e).replace("|", "\\vert ")


def render_model_md(spec: Spec) -> str:
    prog = M.build_step(spec)
    modes = M.modes()
    Phi, Gamma, Xi, Ups, Pi = M.eq19_matrices()
    lines = [
        "# The model pecgen compiles",
        "",
        "Rendered by `make docs` from the sympy objects in `codegen/core/model.py` for "
        f"`spec/{spec.name}.yaml`; do not edit by hand. Equation numbers are the paper's.",
        "",
        "## Plant: three conduction modes (DESIGN §2)",
        "",
        "$\\dot x = A x + b V_{in}$, $x = [i_L, v_C]^T$, $v_o = c\\,x$, $R_t = R + R_C$.",
        "",
    ]
    for m in modes.values():
        lines += [f"**{m.name}**: $A = {_tex(m.A)}$, $b = {_tex(m.b)}$, $c = {_tex(m.c_out)}$", ""]
    lines += [
        "## Eq. 19 (forward Euler of the modes, as the paper writes it)",
        "",
        f"$\\Phi(\\tau) = {_tex(Phi)}$", "",
        f"$\\Gamma(x) = {_tex(Gamma)}$, $\\Xi(\\tau) = {_tex(Xi)}$", "",
        f"$\\Upsilon(\\tau) = {_tex(Ups)}$, $\\Pi(x) = {_tex(Pi)}$", "",
        "$x^{k+1} = \\Phi x^k + \\Gamma u^k + \\Xi V_{in}$; `tests/test_model.py` checks this equals "
        "the Euler step of each mode term by term.",
        "",
        "## Heun's method (Eq. 3)",
        "",
        "$\\hat x = x + h (A x + b V_{in})$, $x^{+} = \\hat x + \\tfrac{h}{2} A (\\hat x - x)$, "
        "with the mode's own $A$; in the off interval $A(\\tau) = \\tau A_{off} + (1-\\tau) A_{dcm}$.",
        "",
        "## tau* (Eq. 20-21, re-derived)",
        "",
        f"$\\tau^* = {_tex(M.tau_star_time(sp.Matrix([M.i_L, M.v_C]), M.V_in, sp.Symbol('h', positive=True)))}$",
        "",
        "In the step (issue 9), CCM or DCM is the sign of Heun's end current with the diode "
        "conducting throughout, $i_{lin} = i + h r + \\tfrac{h^2}{2} g$ ($r$ the off-mode rate, $g$ its "
        "change): $i_L^+ = \\max(i_{lin}, 0)$. The diode's conduction time is the zero of the chord "
        "of that parabola, a guarded ratio (below: no quotient above 1, the denominator at least "
        "$\\epsilon_\\tau$). Off first, it is taken over the whole period once per $u$ and clipped to "
        "$h$ per candidate. `bench/bench_prediction.py` compares the period with the exact "
        "piecewise-linear solution.",
        "",
        "## The controller step (DESIGN §3), as compiled",
        "",
        "Per-sample prologue (hoisted out of the candidate loops):",
        "",
        "| name | expression | meaning |",
        "|---|---|---|",
    ]
    for b in prog.prologue:
        lines.append(f"| `{b.name}` | ${_tex(b.expr)}$ | {b.doc} |")
    for u_ in sorted(prog.candidates):
        lines += ["", f"Candidate program for $u = {u_}$ (a function of the candidate duty $d$):", "",
                  "| name | expression | meaning |", "|---|---|---|"]
        for b in prog.candidates[u_]:
            lines.append(f"| `{b.name}` | ${_tex(b.expr)}$ | {b.doc} |")
    decided = ("enumerated u = 0 then u = 1, d in the order of D; the first minimum wins." if not prog.solver_window
               else f"u = 0 then u = 1, each over the {prog.solver_window} duties of D from the locator's "
                    "$j_{lo,u}$ up (controller.solver: structured, docs/timing.md); the first minimum wins, "
                    "as in the enumeration of all of D.")
    lines += ["", "Decision (Eq. 28): $(u, d)^{opt} = \\arg\\min_{u \\in \\{0,1\\}, d \\in D} J(u, d)$, "
              + decided, ""]
    return "\n".join(lines)


def write_docs(spec: Spec, path: Path = Path("docs/model.md")) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render_model_md(spec))
    return path
