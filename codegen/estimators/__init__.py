"""The online estimators that run beside the step: the PINN and the windowed identifier (from their ONNX models), the identifier's features, and the capacitor health monitor."""
