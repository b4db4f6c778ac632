"""The closed loop in C (DESIGN 9.4): the generated law, its observer and compensator, saturation,
zero-order hold and a fixed-step RK4 plant, for N samples in one C call.

`harness` renders the source (one string: ship it to a worker and compile it there), `compiled`
compiles it once per sha256 and runs it through ctypes, `steps` chooses the RK4 substeps from the
plant's fastest mode. The plant is any CasADi Function f(x, u, p_plant, τ_ext) -> ẋ, independent of
the controller's model.
"""
