"""Running a scene: build its objects, the time loop, output, diagnostics, checkpoints."""
