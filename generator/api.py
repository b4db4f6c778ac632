"""The Python API, re-exported by `import vsagen`: a model file as an object with its CasADi
functions, its layout and manifest, and the build and check the command runs.

    import vsagen
    model = vsagen.load("models/planar2_vsa.yaml")    # spec -> families: the CasADi functions
    alpha = model.function("alpha")                    # a casadi.Function, the graph the C is printed from
    model.build("out/planar2_vsa")                     # emit: render and write atomically
    assert model.check("out/planar2_vsa").passed       # verify: every check of `vsagen check`

The functions below `Model` (`load_model`, `build`, `check`, `render`) take the pipeline's own
`BuiltModel`, for the command line and for code that works on the stages.

May import: errors, version, spec, dynamics, linearize, families, laws, emit, verify.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from collections.abc import Mapping
from pathlib import Path

import casadi as ca

from .emit.codegen import RenderedOutput
from .emit.codegen import render as _render
from .emit.writer import write_output
from .laws import build_model
from .families.model import BuiltModel
from .spec.schema import load_spec
from .verify.check import format_table, run_checks
from .verify.results import CheckResult


def load_model(path: str | Path) -> BuiltModel:
    """Read, validate and build the model file at `path` (raises `errors.UserError` for bad input)."""
    return build_model(load_spec(Path(path)))


def default_directory(model: BuiltModel) -> Path:
    """Where `build` writes and `check` looks by default: generated/<model>/."""
    return Path("generated") / model.spec.name


def render(model: BuiltModel, precision: str | None = None) -> RenderedOutput:
    """The text of every generated file, in `precision` (default: the model's); nothing is written."""
    return _render(model, precision)


def build(model: BuiltModel, out_dir: str | Path | None = None, precision: str | None = None,
          force: bool = False, casadi: bool = False) -> RenderedOutput:
    """Render and write `out_dir` (default generated/<model>/) atomically, with `casadi` also each
    function serialized and its loader; returns what was written."""
    rendered = _render(model, precision, casadi)
    write_output(rendered, Path(out_dir) if out_dir is not None else default_directory(model), force=force)
    return rendered


def check(model: BuiltModel, out_dir: str | Path | None = None, seed: int = 0, samples: int = 20) -> list[CheckResult]:
    """Every check of `vsagen check` on the output in `out_dir` (default generated/<model>/)."""
    directory = Path(out_dir) if out_dir is not None else default_directory(model)
    return run_checks(model, directory, model.spec.path or model.spec.source, seed=seed, samples=samples)


@dataclass(frozen=True)
class Report:
    """The results of every check (`vsagen check`'s table is `str(report)`)."""

    model: str
    results: tuple[CheckResult, ...]

    @property
    def passed(self) -> bool:
        return all(r.passed for r in self.results)

    @property
    def failed(self) -> tuple[CheckResult, ...]:
        return tuple(r for r in self.results if not r.passed)

    def __str__(self) -> str:
        return format_table(self.model, list(self.results))


class Model:
    """A loaded model file: its generated functions as CasADi graphs, its layout and manifest.

    >>> model = load("models/planar2_elastic.yaml")
    >>> model.functions[:3]
    ('dynamics', 'psi', 'psi_inv')
    >>> [(b["name"], b["offset"], b["size"]) for b in model.layout["x"]]
    [('q', 0, 2), ('dq', 2, 2), ('theta', 4, 2), ('dtheta', 6, 2)]
    """

    def __init__(self, built: BuiltModel):
        self.built = built

    @property
    def name(self) -> str:
        return self.built.spec.name

    @property
    def family(self) -> str:
        return self.built.spec.family

    @property
    def functions(self) -> tuple[str, ...]:
        """The names of the generated functions, in the manifest's order."""
        return tuple(g.name for g in self.built.functions)

    def function(self, name: str, params: str | Mapping[str, float] | None = None) -> ca.Function:
        """The casadi.Function the C of `name` is printed from (inputs and outputs named as in the
        manifest; runtime parameters last, as input params).

        With `params="default"` the runtime parameters are bound to the model's declared values, and
        with a mapping to those values (a parameter it does not name keeps its declared value): the
        function has one input fewer, f_bound(a, …) = f(a, …, p). A model without runtime parameters
        has nothing to bind, and its function is returned as it is.

        >>> alpha = load("models/planar2_elastic.yaml").function("alpha")
        >>> alpha.name_in(), alpha.size_out(0)
        (['x', 'params'], (2, 1))
        >>> load("models/planar2_elastic.yaml").function("alpha", params="default").name_in()
        ['x']
        """
        if name not in self.functions:
            raise KeyError(f"{self.name} has no function '{name}'; it has {', '.join(self.functions)}")
        function = self.built.function(name)
        if params is None or not self.parameters:
            return function
        return _bound(function, self._parameter_vector(params))

    def _parameter_vector(self, params: str | Mapping[str, float]) -> list[float]:
        """The declared runtime parameters with `params`' values in their place (in the order of p)."""
        if isinstance(params, str):
            if params != "default":
                raise ValueError(f"params must be 'default' or a mapping of parameter values, not {params!r}")
            params = {}
        unknown = sorted(set(params) - set(self.parameters))
        if unknown:
            raise KeyError(f"{self.name} has no runtime parameter {', '.join(map(repr, unknown))}; "
                           f"it has {', '.join(self.parameters)}")
        return [float(params.get(symbol, value)) for symbol, value in self.parameters.items()]

    @property
    def layout(self) -> dict[str, list[dict]]:
        """Per vector (x, u, z, ...) its blocks: name, offset, size."""
        return {vector: [{"name": b.name, "offset": b.offset, "size": b.size} for b in blocks]
                for vector, blocks in self.built.layout}

    @property
    def parameters(self) -> dict[str, float]:
        """The runtime parameters (input p of every function) and their defaults."""
        return {symbol.name: value for symbol, value in self.built.spec.runtime_parameters}

    @property
    def manifest(self) -> dict:
        """manifest.json of a build in the model's precision (functions, signatures, layout, units)."""
        return json.loads(self.render().as_dict()["manifest.json"])

    def render(self, precision: str | None = None) -> RenderedOutput:
        """The text of every generated file; nothing is written."""
        return render(self.built, precision)

    def build(self, out_dir: str | Path | None = None, precision: str | None = None, force: bool = False,
              casadi: bool = False) -> Path:
        """Write the C, header, manifest and build files to `out_dir` (default generated/<model>/), with
        `casadi` also <model>_<function>.casadi (Function.save) and the loader <model>_casadi.py; returns it."""
        directory = Path(out_dir) if out_dir is not None else default_directory(self.built)
        build(self.built, directory, precision, force, casadi)
        return directory

    def check(self, out_dir: str | Path | None = None, seed: int = 0, samples: int = 20) -> Report:
        """Every check of `vsagen check` on the build in `out_dir` (default generated/<model>/)."""
        return Report(self.name, tuple(check(self.built, out_dir, seed, samples)))

    def __repr__(self) -> str:
        return f"<vsagen.Model {self.name} ({self.family}, {len(self.functions)} functions)>"


def _bound(function: ca.Function, values: list[float]) -> ca.Function:
    """`function` with its last input (params) fixed at `values`: the same graph, one input fewer."""
    names = function.name_in()[:-1]
    inputs = [ca.SX.sym(label, function.size_in(i)) for i, label in enumerate(names)]
    outputs = function.call(inputs + [ca.DM(values)])
    return ca.Function(function.name(), inputs, outputs, names, function.name_out())


def load(path: str | Path) -> Model:
    """The model file at `path`, read, validated and built (raises `vsagen.UserError` for bad input).

    >>> load("models/planar2_vsa.yaml")
    <vsagen.Model planar2_vsa (vsa, 19 functions)>
    """
    return Model(load_model(path))


def import_urdf(urdf: str | Path, family: str, name: str | None = None, lock: tuple[str, ...] = (),
                elastic: tuple[str, ...] = (), vsa: tuple[str, ...] = (), stiffness_model: str | None = None,
                transmission: str | None = None) -> str:
    """The YAML text of a model of the URDF (as `vsagen import-urdf` writes it; placeholders marked).

    >>> text = import_urdf(robots / "ur_description/urdf/ur5_robot.urdf", "elastic")  # doctest: +SKIP
    """
    from .spec.urdf_import import import_urdf as _import

    return _import(Path(urdf), family, name, tuple(lock), tuple(elastic), tuple(vsa), stiffness_model, transmission)
