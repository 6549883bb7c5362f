"""The U-Net, its checkpoints and ONNX export."""
