"""Exporters: trained policies to ONNX, and the character controller to an FMI 2.0 FMU (pythonfmu, or the
native C core)."""
