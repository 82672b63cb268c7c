"""Simulator, scenarios, metrics, study runner, reports, codegen and the CLI."""
