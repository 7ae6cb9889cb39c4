"""The workbench: simulation, metrics, reports and the command line."""
