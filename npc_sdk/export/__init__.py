"""Exporters: torch policies to ONNX (planned) and the character controller to an FMI 2.0 FMU."""
