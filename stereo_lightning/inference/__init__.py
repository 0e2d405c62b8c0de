"""Deployment side: live predictors and ONNX export. Imports the networks, never a
LightningModule."""
