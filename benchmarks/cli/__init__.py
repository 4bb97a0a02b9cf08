"""The command line, ``python -m benchmarks COMMAND`` (docs/cli.md)."""
