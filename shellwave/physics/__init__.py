"""The model as UFL: surface metric, reaction–diffusion models, Koiter energy, volume, contact and loads. Parameters are fem.Constants."""
