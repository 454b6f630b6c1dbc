"""The figures of a solution, as matplotlib Figure objects (no pyplot state)."""
