"""The ``moe-demo`` command line: one module per group of commands, assembled in
:mod:`demo.cli.main`."""
