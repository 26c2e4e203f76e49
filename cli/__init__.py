"""The click application: one thin module per subcommand."""
