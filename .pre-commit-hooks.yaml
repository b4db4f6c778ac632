# pre-commit (https://pre-commit.com) hooks of vsagen. In a project's .pre-commit-config.yaml:
#   - repo: <this repository's URL>
#     rev: <a tag or commit>
#     hooks:
#       - id: vsagen-check
- id: vsagen-check
  name: vsagen check (generated/ current and right for the changed models)
  description: regenerates each model whose file or generated/<model>/ output changed in memory, diffs it against generated/<model>/, compiles and checks the C; fails on an output whose model file was deleted
  entry: vsagen check --changed
  language: python
  files: ^(models|generated)/
  always_run: true
  pass_filenames: true
  require_serial: true
