# pre-commit (https://pre-commit.com) hooks of vsagen. In a project's .pre-commit-config.yaml:
#   - repo: <this repository's URL>
#     rev: <a tag or commit>
#     hooks:
#       - id: vsagen-check
- id: vsagen-check
  name: vsagen check (generated/ current and right for the changed models)
  description: regenerates each changed model file in memory, diffs it against generated/<model>/, compiles and checks the C
  entry: vsagen check
  language: python
  files: ^models/.*\.ya?ml$
  pass_filenames: true
  require_serial: true
