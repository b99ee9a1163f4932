"""`vivride` subcommands: argument parsing and printing only; the work is done elsewhere."""
