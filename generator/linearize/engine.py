"""linearize stage (family-independent): input-output / full-state feedback linearization.

For ẋ = f(x) + G(x) u and output blocks y_b = h_b(x, u), the Lie derivatives are taken by
forward-mode AD, L_f φ = (∂φ/∂x) f = jtimes(φ, x, f), and L_G φ = (∂φ/∂x) G (one forward
sweep per input). Each output component i has its own relative degree r_i: the least k with
L_G L_f^{k-1} h_i ≢ 0 (k = 0 when h_i itself depends on u, an output with feedthrough, h
affine in u). Then

    y_i^{(r_i)} = L_f^{r_i} h_i + L_G L_f^{r_i - 1} h_i u  =  α_i(x) + Q_i(x) u.

Ψ(x) stacks, block by block, the derivatives by order: [h_b; L_f h_b; …], the order-j part
holding only the components with r_i > j (DESIGN 8.1), and the system is fully state
linearizable when Σ r_i = dim x; otherwise dim x − Σ r_i is the dimension of the zero
dynamics. A relative degree is decided numerically: L_G L_f^{k-1} h_i must be nonzero at some
sample point (above NUMERIC_ZERO of the matrix's size there), which also catches cancellations
that the symbolic graph does not show; a structurally nonzero row that vanishes at every
point is reported. A singular Q is reported with the outputs and inputs involved.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import UserError

NUMERIC_ZERO = 1e-10  # relative to the largest entry of the matrix at the same point
RANK_TOLERANCE = 1e-9  # singular values below this fraction of the largest count as zero


@dataclass(frozen=True)
class OutputBlock:
    """A named block of outputs y = h(x) (or h(x, u) for an output with feedthrough), e.g. ("q", q)."""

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
    rate: ca.SX | None = None  # f + G u as the builder wrote it (cheaper to evaluate than f + G u), if given

    @property
    def dynamics(self) -> ca.SX:
        """ẋ = f(x) + G(x) u, in the builder's form when it gave one."""
        return self.rate if self.rate is not None else self.f + self.g @ self.u

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(f"{b.name}[{i}]" for b in self.outputs for i in range(b.expression.numel()))


@dataclass(frozen=True)
class Chain:
    """One output block: its components' relative degrees and derivatives[j] = L_f^j h (all
    components; up to the largest degree, the last one the top of the highest components)."""

    name: str
    degrees: tuple[int, ...]
    derivatives: tuple[ca.SX, ...]
    alpha: ca.SX  # per component α_i = L_f^{r_i} h_i
    decoupling: ca.SX  # per component Q_i = L_G L_f^{r_i − 1} h_i (∂h_i/∂u for r_i = 0)

    @property
    def size(self) -> int:
        return len(self.degrees)

    @property
    def relative_degree(self) -> int:
        """The block's one relative degree (for families whose components share it)."""
        if len(set(self.degrees)) != 1:
            raise ValueError(f"the components of {self.name} have relative degrees {self.degrees}")
        return self.degrees[0]

    @property
    def psi(self) -> ca.SX:
        """The block's part of z: order by order, the components whose degree exceeds the order."""
        return ca.vertcat(*[self.derivatives[j][i] for j in range(max(self.degrees))
                            for i in range(self.size) if self.degrees[i] > j])


@dataclass(frozen=True)
class Linearization:
    chains: tuple[Chain, ...]
    psi: ca.SX  # Ψ(x)
    alpha: ca.SX  # stacked L_f^{r_i} h_i, rows follow the outputs
    decoupling: ca.SX  # stacked L_G L_f^{r_i - 1} h_i, rows follow y, columns follow u
    state_dimension: int
    report: tuple[str, ...]
    defect: str | None  # why Q is singular, None when it is regular

    @property
    def total_degree(self) -> int:
        return sum(sum(c.degrees) for c in self.chains)

    @property
    def zero_dynamics_dimension(self) -> int:
        return self.state_dimension - self.total_degree

    @property
    def full_state(self) -> bool:
        return self.zero_dynamics_dimension == 0

    @property
    def degrees(self) -> tuple[int, ...]:
        return tuple(d for c in self.chains for d in c.degrees)


def lie(phi: ca.SX, x: ca.SX, field: ca.SX) -> ca.SX:
    """L_field φ = (∂φ/∂x) field, by forward-mode AD (one sweep per column of `field`)."""
    return ca.jtimes(phi, x, field)


def evaluate(expr: ca.SX, system: ControlAffineSystem, points) -> list[np.ndarray]:
    """expr (a function of x and p) at every sample point (x, p)."""
    function = ca.Function("probe", [system.x, system.p], [ca.densify(expr)])
    return [np.array(function(x, p), dtype=float) for x, p in points]


def _nonzero_rows(matrix: ca.SX, system: ControlAffineSystem, points) -> list[bool]:
    """Rows that are numerically nonzero at one sample point at least."""
    nonzero = np.zeros(matrix.shape[0], dtype=bool)
    for value in evaluate(matrix, system, points):
        scale = max(1.0, float(np.max(np.abs(value)))) if value.size else 1.0
        nonzero |= np.max(np.abs(value), axis=1) > NUMERIC_ZERO * scale if value.size else False
    return nonzero.tolist()


def _structurally_nonzero(row: ca.SX) -> bool:
    return any(not row[0, j].is_zero() for j in range(row.shape[1]))


def _feedthrough(block: OutputBlock, system: ControlAffineSystem) -> tuple[ca.SX, ca.SX]:
    """(h at u = 0, ∂h/∂u); h must be affine in u."""
    h = block.expression
    h_u = ca.jacobian(h, system.u)
    if ca.depends_on(h_u, system.u):
        raise UserError(f"output {block.name} is not affine in the inputs")
    return ca.substitute(h, system.u, ca.DM.zeros(system.u.shape)), h_u


def _chain(block: OutputBlock, system: ControlAffineSystem, points, report: list[str]) -> Chain:
    """Differentiate h along f until every component sees an input (at most dim x times)."""
    n_x = system.x.numel()
    h0, h_u = _feedthrough(block, system)
    size = h0.numel()
    degrees: list[int | None] = [None] * size
    derivatives = [h0]
    for k in range(0, n_x + 1):
        lg = h_u if k == 0 else lie(derivatives[k - 1], system.x, system.g)
        for i, nonzero in enumerate(_nonzero_rows(lg, system, points)):
            if degrees[i] is None and nonzero:
                degrees[i] = k
            elif degrees[i] is None and k > 0 and _structurally_nonzero(lg[i, :]):
                report.append(f"output {block.name}[{i}]: L_G L_f^{k - 1} h is structurally nonzero but vanished "
                              "at every sample point (taken as zero)")
        if all(d is not None for d in degrees):
            break
        if k > 0:
            derivatives.append(lie(derivatives[k - 1], system.x, system.f))
    missing = [i for i, d in enumerate(degrees) if d is None]
    if missing:
        raise UserError(f"output {block.name}[{', '.join(map(str, missing))}] has no relative degree: no input "
                        f"({', '.join(system.input_names)}) appears in any of its first {n_x} time derivatives")
    if len(set(degrees)) == 1:
        report.append(f"output {block.name}: relative degree {degrees[0]} for each of its {size} components")
    else:
        report.append(f"output {block.name}: relative degrees {', '.join(map(str, degrees))}")
    if len(derivatives) == max(degrees):  # the highest components' top derivative L_f^r h
        derivatives.append(lie(derivatives[-1], system.x, system.f))
    rows = [h_u[i, :] if r == 0 else lie(derivatives[r - 1][i], system.x, system.g) for i, r in enumerate(degrees)]
    return Chain(block.name, tuple(degrees), tuple(derivatives),
                 ca.vertcat(*[derivatives[r][i] for i, r in enumerate(degrees)]), ca.vertcat(*rows))


def relative_degrees(system: ControlAffineSystem, points, report: list[str]) -> tuple[tuple[Chain, ...], ca.SX, ca.SX]:
    """The output chains, α and Q of `system` (rows follow the outputs, columns the inputs)."""
    chains = tuple(_chain(block, system, points, report) for block in system.outputs)
    return chains, ca.vertcat(*[c.alpha for c in chains]), ca.vertcat(*[c.decoupling for c in chains])


def rank_of(value: np.ndarray) -> int:
    """Numeric rank: singular values above RANK_TOLERANCE of the largest."""
    if not value.size:
        return 0
    s = np.linalg.svd(value, compute_uv=False)
    return int(np.sum(s > RANK_TOLERANCE * max(s[0], np.finfo(float).tiny)))


def numeric_rank(matrix: ca.SX, system: ControlAffineSystem, points) -> int:
    """The generic rank of a matrix function: its largest numeric rank over the sample points."""
    return max([0] + [rank_of(value) for value in evaluate(matrix, system, points)])


def linearize(system: ControlAffineSystem, points: list[tuple[np.ndarray, np.ndarray]]) -> Linearization:
    """Relative degrees, Ψ, α and Q of `system`; `points` are sample (x, p) for the numeric tests."""
    report: list[str] = []
    chains, alpha, decoupling = relative_degrees(system, points, report)
    defect = structural_defect(decoupling, system) or numeric_defect(decoupling, system, points)
    total = sum(sum(c.degrees) for c in chains)
    n_x = system.x.numel()
    if defect:
        report.append(defect)
    elif total == n_x:
        report.append(f"full state linearization: sum of relative degrees {total} = dim x")
    else:
        report.append(f"input-output linearization only: sum of relative degrees {total} < dim x = {n_x}; "
                      f"zero dynamics of dimension {n_x - total}")
    return Linearization(chains, ca.vertcat(*[c.psi for c in chains]), alpha, decoupling, n_x, tuple(report), defect)


def numeric_defect(decoupling: ca.SX, system: ControlAffineSystem, points) -> str | None:
    """A structurally regular Q that is rank deficient at every sample point is reported too."""
    m, k = decoupling.shape
    rank = numeric_rank(decoupling, system, points)
    if rank >= m:
        return None
    return (f"the decoupling matrix ({m} x {k}) is structurally regular but numerically singular "
            f"at every one of {len(points)} sample points (rank {rank})")


def structural_defect(decoupling: ca.SX, system: ControlAffineSystem) -> str | None:
    """None when Q is structurally regular, else a sentence naming the outputs and inputs involved."""
    decoupling = ca.sparsify(decoupling)  # explicit zeros are not structural nonzeros
    m, k = decoupling.shape
    rank = ca.sprank(decoupling.sparsity())
    if rank >= m and k >= m:
        return None
    names = system.output_names
    zero_rows = [names[i] for i in range(m) if not _structurally_nonzero(decoupling[i, :])]
    zero_cols = [system.input_names[j] for j in range(k) if not _structurally_nonzero(decoupling[:, j].T)]
    return (f"the decoupling matrix ({m} x {k}) is structurally singular (structural rank {rank}); "
            f"outputs whose highest derivative sees no input: {', '.join(zero_rows) or 'none'}; "
            f"inputs that reach no output: {', '.join(zero_cols) or 'none'}")


@dataclass(frozen=True)
class Verdict:
    """What a family that derives Ψ, α and Q itself takes from this stage, as plain data: the report,
    each chain's name and degrees, the defect, and the generic Ψ, α, Q at the sample points (the
    cross-check's reference). It pickles, so a family may have it computed apart (`verdict`)."""

    report: tuple[str, ...]
    chains: tuple[tuple[str, tuple[int, ...]], ...]
    defect: str | None
    values: dict[str, list[np.ndarray]]  # "psi", "alpha", "decoupling" -> one array per sample point


def verdict(system: ControlAffineSystem, points: list[tuple[np.ndarray, np.ndarray]]) -> Verdict:
    """`linearize(system, points)` reduced to its `Verdict`."""
    lin = linearize(system, points)
    return Verdict(lin.report, tuple((c.name, c.degrees) for c in lin.chains), lin.defect,
                   {name: evaluate(getattr(lin, name), system, points) for name in ("psi", "alpha", "decoupling")})
