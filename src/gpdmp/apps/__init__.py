"""Layer 4, applications: the experiments, their evaluation, figures, the viewer and the CLI."""
