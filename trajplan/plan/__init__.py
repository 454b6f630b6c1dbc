"""Planning: the exact evaluation of profiles, the refinement, the pipeline, the solution (pure data) and its
verification (README §3–§5)."""
