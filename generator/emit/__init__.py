"""emit stage: C and files (sections 2.6 and 4 of DESIGN.md).

Takes a `BuiltModel` (and a precision). Returns the text of every generated file
(`codegen.render`, free text escaped per target by `escape`), written atomically by `writer`.
May import: errors, version, background, spec, families, laws.
"""
