"""The `ilc` command line: one module per command, wired together in cli.main."""
