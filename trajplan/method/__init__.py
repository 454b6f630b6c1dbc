"""The method, on arrays only (README §2–§5): profiles, admissible sets of T, the criterion, the chromosome, the
genetic search and the local solver. Nothing here knows a robot or a task."""
