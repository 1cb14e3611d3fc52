"""Background work: the jobs machinery and the task code it runs (synthesis, posture correction)."""
