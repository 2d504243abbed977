"""Validation harness for swimmer FMUs: runs an FMU through fmpy only (``runner``), in fresh
processes, and checks what it computes against the physics it claims."""
