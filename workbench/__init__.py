"""The workbench: time and simulation (:mod:`workbench.sim`), analysis (:mod:`workbench.analysis`), studies
(:mod:`workbench.study`) and the application (command line, runs, plots, tuning helpers)."""
