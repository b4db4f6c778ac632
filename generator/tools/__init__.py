"""tools: commands built on top of the generated C (simulate, firmware-report, fuzzing, info).

Takes a `BuiltModel` and what the stages below provide (rendered C, compiled libraries, samplers).
Returns reports, plots, CSV and firmware measurements; nothing below depends on a tool.
May import: errors, version, progress, spec, dynamics, linearize, families, laws, emit, verify.
"""
