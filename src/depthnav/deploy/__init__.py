"""Deployment: exported model files (TorchScript, torch.export, ONNX) and predictions from them."""
