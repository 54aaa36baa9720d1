"""Post-processing of written runs: figures."""
