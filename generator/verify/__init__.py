"""verify stage: what `vsagen check` proves (section 5 of DESIGN.md).

Takes a `BuiltModel`, its rendering and an output directory.
Returns `CheckResult`s: freshness, strict compiles (`ccompile`), C = CasADi graph, family consistency (`consistency`).
May import: errors, version, progress, spec, dynamics, linearize, families, laws, emit.
"""
