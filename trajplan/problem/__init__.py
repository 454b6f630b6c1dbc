"""The problem: the task as pure data (spec), bound to its robot (bind), its scene and its memory budget (README §1)."""
