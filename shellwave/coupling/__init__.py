"""The chemo-mechanical operator splitting: one coupled step, step cuts, adaptive substeps."""
