"""Command-line interface (typer): thin shells over the pipeline stages."""
