"""The `towerkit` command line (typer): thin wrappers over the library."""
