"""linearize stage (family-independent): input-output / full-state feedback linearization.

For ẋ = f(x) + G(x) u and output blocks y_b = h_b(x), the Lie derivatives are taken by
forward-mode AD, L_f φ = (∂φ/∂x) f = jtimes(φ, x, f), and L_G φ = (∂φ/∂x) G (one forward
sweep per input). The relative degree r_i of an output component is the least k with
L_G L_f^{k-1} h_i ≢ 0. Then

    y_i^{(r_i)} = L_f^{r_i} h_i + L_G L_f^{r_i - 1} h_i u  =  α_i(x) + Q_i(x) u,

Ψ(x) stacks [h_b, L_f h_b, …, L_f^{r_b - 1} h_b] block by block, and the system is fully
state linearizable when Σ r_i = dim x; otherwise dim x − Σ r_i is the dimension of the zero
dynamics. A structurally singular Q (structural rank < number of outputs) is reported with
the outputs and inputs involved. Structural findings are confirmed numerically at sample
points; disagreements are reported, not hidden.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import UserError

NUMERIC_ZERO = 1e-12


@dataclass(frozen=True)
class OutputBlock:
    """A named block of outputs y = h(x), e.g. ("q", q)."""

    name: str
    expression: ca.SX


@dataclass(frozen=True)
class ControlAffineSystem:
    """ẋ = f(x) + G(x) u with outputs; `p` are runtime parameters (may be empty)."""

    x: ca.SX
    u: ca.SX
    p: ca.SX
    f: ca.SX
    g: ca.SX
    outputs: tuple[OutputBlock, ...]
    input_names: tuple[str, ...]  # one per input component, for messages


@dataclass(frozen=True)
class Chain:
    """One output block and its Lie derivatives h, L_f h, …, L_f^{r-1} h."""

    name: str
    size: int
    relative_degree: int
    derivatives: tuple[ca.SX, ...]


@dataclass(frozen=True)
class Linearization:
    chains: tuple[Chain, ...]
    psi: ca.SX  # Ψ(x)
    alpha: ca.SX  # stacked L_f^{r} h
    decoupling: ca.SX  # stacked L_G L_f^{r-1} h, rows follow y, columns follow u
    state_dimension: int
    report: tuple[str, ...]
    defect: str | None  # why Q is structurally singular, None when it is regular

    @property
    def total_degree(self) -> int:
        return sum(c.relative_degree * c.size for c in self.chains)

    @property
    def zero_dynamics_dimension(self) -> int:
        return self.state_dimension - self.total_degree

    @property
    def full_state(self) -> bool:
        return self.zero_dynamics_dimension == 0


def lie(phi: ca.SX, x: ca.SX, field: ca.SX) -> ca.SX:
    """L_field φ = (∂φ/∂x) field, by forward-mode AD (one sweep per column of `field`)."""
    return ca.jtimes(phi, x, field)


def _numeric_nonzero(expr: ca.SX, system: ControlAffineSystem, points: list[np.ndarray]) -> bool:
    function = ca.Function("probe", [system.x, system.p], [ca.densify(expr)])
    return any(np.max(np.abs(np.array(function(x, p)))) > NUMERIC_ZERO for x, p in points)


def _structurally_nonzero(row: ca.SX) -> bool:
    return any(not row[0, j].is_zero() for j in range(row.shape[1]))


def _chain(block: OutputBlock, system: ControlAffineSystem, points, report: list[str]) -> Chain:
    """Differentiate h along f until every component sees an input (at most dim x times)."""
    n_x = system.x.numel()
    size = block.expression.numel()
    degrees: list[int | None] = [None] * size
    derivatives = [block.expression]
    for k in range(1, n_x + 1):
        lg = lie(derivatives[-1], system.x, system.g)
        for i in range(size):
            if degrees[i] is None and _structurally_nonzero(lg[i, :]):
                degrees[i] = k
                if not _numeric_nonzero(lg[i, :], system, points):
                    report.append(f"output {block.name}[{i}]: L_G L_f^{k - 1} h is structurally nonzero but "
                                  "vanished at every sample point; relative degree taken structurally")
        if all(d is not None for d in degrees):
            break
        derivatives.append(lie(derivatives[-1], system.x, system.f))
    missing = [i for i, d in enumerate(degrees) if d is None]
    if missing:
        raise UserError(f"output {block.name}[{', '.join(map(str, missing))}] has no relative degree: no input "
                        f"({', '.join(system.input_names)}) appears in any of its first {n_x} time derivatives")
    if len(set(degrees)) != 1:
        raise UserError(f"the components of output {block.name} have different relative degrees {degrees}; "
                        "vsagen needs one relative degree per output block")
    report.append(f"output {block.name}: relative degree {degrees[0]} for each of its {size} components")
    return Chain(block.name, size, degrees[0], tuple(derivatives))


def linearize(system: ControlAffineSystem, points: list[tuple[np.ndarray, np.ndarray]]) -> Linearization:
    """Relative degrees, Ψ, α and Q of `system`; `points` are sample (x, p) for numeric confirmation."""
    report: list[str] = []
    chains = tuple(_chain(block, system, points, report) for block in system.outputs)
    tops = [c.derivatives[-1] for c in chains]
    decoupling = ca.vertcat(*[lie(t, system.x, system.g) for t in tops])
    defect = structural_defect(decoupling, system) or numeric_defect(decoupling, system, points)
    total = sum(c.relative_degree * c.size for c in chains)
    n_x = system.x.numel()
    if defect:
        report.append(defect)
    elif total == n_x:
        report.append(f"full state linearization: sum of relative degrees {total} = dim x")
    else:
        report.append(f"input-output linearization only: sum of relative degrees {total} < dim x = {n_x}; "
                      f"zero dynamics of dimension {n_x - total}")
    return Linearization(chains, ca.vertcat(*[d for c in chains for d in c.derivatives]),
                         ca.vertcat(*[lie(t, system.x, system.f) for t in tops]), decoupling, n_x,
                         tuple(report), defect)


def numeric_defect(decoupling: ca.SX, system: ControlAffineSystem, points) -> str | None:
    """A structurally regular Q that is rank deficient at every sample point is reported too."""
    function = ca.Function("decoupling_probe", [system.x, system.p], [ca.densify(decoupling)])
    conditions = []
    for x, p in points:
        singular_values = np.linalg.svd(np.array(function(x, p)), compute_uv=False)
        conditions.append(singular_values[-1] / max(singular_values[0], np.finfo(float).tiny))
    if conditions and max(conditions) < 1e-12:
        return (f"the decoupling matrix ({decoupling.shape[0]} x {decoupling.shape[1]}) is structurally regular but "
                f"numerically singular at every one of {len(points)} sample points")
    return None


def structural_defect(decoupling: ca.SX, system: ControlAffineSystem) -> str | None:
    """None when Q is structurally regular, else a sentence naming the outputs and inputs involved."""
    decoupling = ca.sparsify(decoupling)  # explicit zeros are not structural nonzeros
    m, k = decoupling.shape
    rank = ca.sprank(decoupling.sparsity())
    if rank >= m and k >= m:
        return None
    names = [f"{b.name}[{i}]" for b in system.outputs for i in range(b.expression.numel())]
    zero_rows = [names[i] for i in range(m) if not _structurally_nonzero(decoupling[i, :])]
    zero_cols = [system.input_names[j] for j in range(k) if not _structurally_nonzero(decoupling[:, j].T)]
    return (f"the decoupling matrix ({m} x {k}) is structurally singular (structural rank {rank}); "
            f"outputs whose highest derivative sees no input: {', '.join(zero_rows) or 'none'}; "
            f"inputs that reach no output: {', '.join(zero_cols) or 'none'}")
