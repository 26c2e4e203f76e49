"""Stages: `run(...)` over files, one module per subcommand."""
