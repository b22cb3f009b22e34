"""One thin module per `gazemimic` subcommand.

Each module declares `HELP` (one line), `add_arguments(parser)` and `run(args)`: it reads its params
section, calls the library, and nothing else. Its top level imports only the standard library and
`gazemimic.stages.options`, so that `gazemimic` imports just the one stage a command runs (and `dvc.yaml`
can list a stage's code as the import closure of its module: `tests/test_dvc_deps.py`).
"""
