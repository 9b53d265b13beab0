"""The PINN (paper Section III): an MLP with tanh hidden layers and a linear output (Eq. 8),
and its physics residual (Eq. 17-18) lowered from the compiler's sympy model to torch.

Inputs: four consecutive samples of (i_L, v_C, u, d, V_in), standardised. Outputs
(standardised): the next state x~^{k+1} (Eq. 15), the next switch pattern u~^{k+1}, and
Psi~ = [L, C, R, R_L, R_C]. At export the standardisation is folded into the first and last
layers, so the ONNX graph maps SI inputs to SI outputs.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp
import torch
from torch import nn

from codegen.core import contract
from codegen.core import model as M

from .data import FEATURES, WINDOW

N_IN = contract.PINN_N_IN
OUTPUTS = contract.PINN_OUTPUTS
N_OUT = contract.PINN_N_OUT


def feature_matrix() -> np.ndarray:
    """The linear map from the raw window to the network's features: the newest i_L, v_C
    and V_in, every u and d, and the sample-to-sample increments of i_L and v_C (the
    information about L and C lives in those millivolt-scale increments, which a
    standardisation of the raw 24 V samples would bury). Folded into the first layer."""
    nf = len(FEATURES)
    col = {f: k for k, f in enumerate(FEATURES)}
    rows = []

    def unit(j, f, sign=1.0, row=None):
        r = np.zeros(N_IN) if row is None else row
        r[j * nf + col[f]] += sign
        return r
    new = WINDOW - 1
    rows += [unit(new, "i_L"), unit(new, "v_C"), unit(new, "v_in")]
    rows += [unit(j, "u") for j in range(WINDOW)] + [unit(j, "d") for j in range(WINDOW)]
    for f in ("i_L", "v_C"):
        rows += [unit(j - 1, f, -1.0, unit(j, f)) for j in range(1, WINDOW)]
    return np.array(rows)


F_MATRIX = feature_matrix()
N_FEAT = F_MATRIX.shape[0]


class MLP(nn.Module):
    def __init__(self, hidden: tuple[int, ...]):
        super().__init__()
        layers: list[nn.Module] = []
        width = N_FEAT
        for h in hidden:
            layers += [nn.Linear(width, h), nn.Tanh()]
            width = h
        layers.append(nn.Linear(width, N_OUT))
        self.net = nn.Sequential(*layers)

    def forward(self, x):
        return self.net(x)


@dataclass
class Scaling:
    """Standardisation: z = (x - mean) / std, per input feature and per output."""
    in_mean: np.ndarray
    in_std: np.ndarray
    out_mean: np.ndarray
    out_std: np.ndarray

    @staticmethod
    def fit(X: np.ndarray, Y: np.ndarray) -> "Scaling":
        """X: features (``X_raw @ F_MATRIX.T``), Y: targets."""
        def std(a):
            s = a.std(axis=0)
            return np.where(s > 1e-12 * (1 + np.abs(a.mean(axis=0))), s, 1.0)
        return Scaling(X.mean(axis=0), std(X), Y.mean(axis=0), std(Y))


LAST = (WINDOW - 1) * len(FEATURES)      # column of the newest sample's i_L (v_C follows)


def targets(X: np.ndarray, x_next: np.ndarray, u_next: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """What the MLP learns: the state *increment* over the next period (the skip connection
    adds x^k back), the next switch pattern, and Psi."""
    return np.column_stack([x_next - X[:, LAST:LAST + 2], u_next, psi])


class Skip(nn.Module):
    """x^k routed to the state outputs: estimate = MLP(window) + S window."""

    def __init__(self):
        super().__init__()
        self.lin = nn.Linear(N_IN, N_OUT, bias=False)
        with torch.no_grad():
            self.lin.weight.zero_()
            self.lin.weight[0, LAST] = 1.0
            self.lin.weight[1, LAST + 1] = 1.0

    def forward(self, x):
        return self.lin(x)


class Estimator(nn.Module):
    """The exported graph: folded MLP plus the skip connection (Gemm, Tanh, Add only)."""

    def __init__(self, mlp: nn.Sequential):
        super().__init__()
        self.mlp = mlp
        self.skip = Skip().double()

    def forward(self, x):
        return self.mlp(x) + self.skip(x)


def averaged_rate():
    """f(x, d, V_in; Psi) of the state-space-averaged converter, d A_on + (1 - d) A_off
    (DESIGN §2 modes, CCM), as a function of torch tensors (lambdified from sympy)."""
    modes = M.modes()
    x = sp.Matrix([M.i_L, M.v_C])
    f = (M.d * modes["on"].A + (1 - M.d) * modes["off"].A) * x + modes["on"].b * M.V_in
    args = (M.i_L, M.v_C, M.d, M.V_in, M.L, M.C, M.R, M.R_L, M.R_C)
    # plain arithmetic only: the lambdified function works on torch tensors as it is
    fi = sp.lambdify(args, sp.simplify(f[0]), modules=[{}])
    fv = sp.lambdify(args, sp.simplify(f[1]), modules=[{}])
    return fi, fv


class Physics:
    """Eq. 17-18: the forward-Euler residual m^{k+1} - m^k - T f(m^k, d^k) of the averaged
    ODE with the network's own Psi~, in standardised state units."""

    def __init__(self, T: float, sc: Scaling, psi_nominal: np.ndarray, x_std: np.ndarray):
        self.fi, self.fv = averaged_rate()
        self.T = T
        self.x_std = torch.tensor(x_std, dtype=torch.float64)
        # Psi~ enters f clamped to [0.1, 10] x nominal: an early wild estimate (C -> 0)
        # cannot blow the residual up
        self.psi_lo = torch.tensor(psi_nominal * 0.1, dtype=torch.float64)
        self.psi_hi = torch.tensor(psi_nominal * 10.0, dtype=torch.float64)

    def rate(self, i, v, d, vin, psi):
        L, C, R, RL, RC = (psi[:, k] for k in range(5))
        return self.fi(i, v, d, vin, L, C, R, RL, RC), self.fv(i, v, d, vin, L, C, R, RL, RC)

    def residual(self, X_si, pred_si):
        last = (WINDOW - 1) * len(FEATURES)
        i, v, d, vin = X_si[:, last], X_si[:, last + 1], X_si[:, last + 3], X_si[:, last + 4]
        psi = torch.maximum(torch.minimum(pred_si[:, 3:], self.psi_hi), self.psi_lo)
        fi, fv = self.rate(i, v, d, vin, psi)
        ri = (pred_si[:, 0] - i - self.T * fi) / self.x_std[0]
        rv = (pred_si[:, 1] - v - self.T * fv) / self.x_std[1]
        return torch.stack([ri, rv], dim=1)

    def backward_step(self, X: np.ndarray, psi: np.ndarray) -> np.ndarray:
        """Eq. 17 bwd: m^{k-1} = m^k - T f(m^k, d^k): one synthetic sample before the window
        (the window shifted back one period, its oldest sample reverse-integrated)."""
        nf = len(FEATURES)
        t = torch.tensor
        i, v, u, d, vin = (t(X[:, k]) for k in range(nf))
        fi, fv = self.rate(i, v, d, vin, t(psi))
        prev = np.column_stack([(i - self.T * fi).numpy(), (v - self.T * fv).numpy(), X[:, 2], X[:, 3], X[:, 4]])
        return np.hstack([prev, X[:, : (WINDOW - 1) * nf]])


def folded(model: MLP, sc: Scaling) -> "Estimator":
    """The network with its standardisation folded into the first and last Linear layers,
    plus the skip connection: SI window in, SI estimate out."""
    layers = [m for m in model.net]
    out = []
    for k, m in enumerate(layers):
        if isinstance(m, nn.Linear):
            W, b = m.weight.detach().double().clone(), m.bias.detach().double().clone()
            if k == 0:
                mu, sd = torch.tensor(sc.in_mean), torch.tensor(sc.in_std)
                b = b - W @ (mu / sd)
                W = (W / sd) @ torch.tensor(F_MATRIX)          # raw window -> features folded in
            if k == len(layers) - 1:
                mo, so = torch.tensor(sc.out_mean), torch.tensor(sc.out_std)
                W = W * so[:, None]
                b = b * so + mo
            lin = nn.Linear(W.shape[1], W.shape[0]).double()
            with torch.no_grad():
                lin.weight.copy_(W)
                lin.bias.copy_(b)
            out.append(lin)
        else:
            out.append(m)
    return Estimator(nn.Sequential(*out).double())
