"""Exports of the arm and its controllers for other tools: FMI 2.0 FMUs and embedded C code."""
