"""Running a scene: build its objects, the time loops (rigid and coupled), output, diagnostics, checkpoints."""
