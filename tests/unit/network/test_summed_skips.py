"""summed_skips: the U-Net without its decoder's concatenations computes the same function."""

from __future__ import annotations

import io

import onnx
import onnxruntime
import pytest
import torch

from depthloop.network.export import BATCH_AXIS, onnx_bytes
from depthloop.network.summed_skips import SummedUp, summed_skips
from depthloop.network.unet import UNet


def trained_unet(in_channels: int, separable: bool) -> UNet:
    """A small U-Net whose BatchNorm statistics and affine weights are not the identity."""
    torch.manual_seed(3)
    model = UNet(in_channels, out_channels=3, base_width=4, depth=3, separable=separable)
    with torch.no_grad():
        for module in model.modules():
            if isinstance(module, torch.nn.BatchNorm2d):
                assert module.running_mean is not None and module.running_var is not None
                module.weight.uniform_(0.5, 1.5)
                module.bias.uniform_(-0.3, 0.3)
                module.running_mean.uniform_(-0.5, 0.5)
                module.running_var.uniform_(0.5, 2.0)
    return model.eval()


@pytest.mark.parametrize("separable", [True, False])
@pytest.mark.parametrize("size", [(24, 40), (21, 37)])  # (height, width); odd: padded skips
def test_summed_skips_computes_the_same_function(separable, size):
    model = trained_unet(5, separable)
    summed = summed_skips(model)
    assert all(isinstance(block, SummedUp) for block in summed.ups)
    x = torch.rand(2, 5, *size) * 3.0
    with torch.inference_mode():
        expected, found = model(x), summed(x)
    assert found.shape == expected.shape
    torch.testing.assert_close(found, expected, rtol=1e-5, atol=1e-5)
    assert not any(isinstance(block, SummedUp) for block in model.ups)  # the original kept


def test_the_exported_graph_sums_with_the_batch_axis_named():
    graph = onnx.load(io.BytesIO(onnx_bytes(trained_unet(2, True), (2, 16, 32)))).graph
    operators = {node.op_type for node in graph.node}
    assert "Concat" not in operators and "Sum" in operators
    activations = [value.type.tensor_type.shape.dim for value in graph.value_info]
    assert any(len(dims) == 4 for dims in activations)
    assert all(dims[0].dim_param == BATCH_AXIS for dims in activations if len(dims) == 4)


def test_onnxruntime_runs_each_sum_inside_a_convolution(tmp_path):
    options = onnxruntime.SessionOptions()
    options.optimized_model_filepath = str(tmp_path / "optimized.onnx")
    data = onnx_bytes(trained_unet(2, True), (2, 16, 32))
    onnxruntime.InferenceSession(data, options, providers=["CPUExecutionProvider"])
    nodes = onnx.load(options.optimized_model_filepath).graph.node
    if not any(node.domain == "com.microsoft.nchwc" for node in nodes):
        pytest.skip("this CPU's onnxruntime does not use the NCHWc layout that fuses the sums")
    # the named batch axis lets it show that both inputs of a Sum have one shape
    assert not {node.op_type for node in nodes} & {"Sum", "Add", "Relu", "Concat"}
