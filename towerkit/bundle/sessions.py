"""onnxruntime sessions for bundle models: built from bytes, explicit threads, no spin-waiting, no external data.

onnxruntime spin-waits on its worker threads by default; next to OpenCV and video decoding on two cores that
steals the CPU they need (an ROI pipeline ran 1.7x slower, docs/CONVENTIONS.md section 10), so spinning is always off here.
A model is refused when any tensor points at external data: a bundle's checksums cover only its own files, and an
external-data path could make the runtime read any file on the machine.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from towerkit.bundle.manifest import TensorSpec
from towerkit.errors import BundleError

_ORT_TYPES = {
    "tensor(float)": "float32", "tensor(double)": "float64", "tensor(bool)": "bool", "tensor(int64)": "int64",
    "tensor(int32)": "int32", "tensor(uint8)": "uint8", "tensor(float16)": "float16",
}


def session_options(threads: int = 1) -> Any:
    """SessionOptions with `threads` intra-op threads, one inter-op thread, sequential execution, no spinning."""
    import onnxruntime as ort

    if threads < 1:
        raise BundleError(f"onnxruntime threads must be >= 1 (got {threads})")
    options = ort.SessionOptions()
    options.intra_op_num_threads = int(threads)
    options.inter_op_num_threads = 1
    options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    options.add_session_config_entry("session.inter_op.allow_spinning", "0")
    options.log_severity_level = 3
    return options


def make_session(model_bytes: bytes, name: str, threads: int = 1) -> Any:
    """An onnxruntime CPU InferenceSession for `model_bytes` (checked for external data first)."""
    import onnxruntime as ort

    check_no_external_data(model_bytes, name)
    try:
        return ort.InferenceSession(model_bytes, sess_options=session_options(threads), providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own exception types for malformed graphs
        raise BundleError(f"{name}: onnxruntime cannot load this model ({type(exc).__name__}: {str(exc)[:200]})") from None


def _graph_tensors(graph: Any) -> Iterator[Any]:
    """Every TensorProto of a graph and its subgraphs: initializers, sparse initializers, attribute tensors."""
    yield from graph.initializer
    for sparse in graph.sparse_initializer:
        yield sparse.values
        yield sparse.indices
    yield from _node_tensors(graph.node)


def _node_tensors(nodes: Any) -> Iterator[Any]:
    """The tensors in nodes' attributes, subgraphs included."""
    for node in nodes:
        for attribute in node.attribute:
            if attribute.HasField("t"):
                yield attribute.t
            yield from attribute.tensors
            if attribute.HasField("g"):
                yield from _graph_tensors(attribute.g)
            for sub in attribute.graphs:
                yield from _graph_tensors(sub)


def _model_tensors(model: Any) -> Iterator[Any]:
    """Every tensor of a model: its graph's and those inside its local functions (`model.functions`)."""
    yield from _graph_tensors(model.graph)
    for function in model.functions:
        yield from _node_tensors(function.node)


def check_no_external_data(model_bytes: bytes, name: str) -> Any:
    """Parse an ONNX model (never following external data) and refuse any tensor stored outside it."""
    import onnx
    from google.protobuf.message import DecodeError

    try:
        model = onnx.load_model_from_string(model_bytes)
    except (DecodeError, ValueError, RuntimeError) as exc:
        raise BundleError(f"{name}: not an ONNX model ({type(exc).__name__}: {exc})") from None
    for tensor in _model_tensors(model):
        if tensor.data_location == onnx.TensorProto.EXTERNAL or len(tensor.external_data):
            location = next((e.value for e in tensor.external_data if e.key == "location"), "?")
            raise BundleError(
                f"{name}: tensor {tensor.name!r} uses external data ({location!r}); bundle models must hold all "
                "their weights (re-export without external data)"
            )
    return model


def signature(session: Any) -> tuple[tuple[TensorSpec, ...], tuple[TensorSpec, ...]]:
    """(inputs, outputs) of a session as TensorSpecs; dynamic axes keep their names."""
    def spec(arg: Any) -> TensorSpec:
        shape = tuple(d if isinstance(d, int) else str(d) for d in arg.shape)
        return TensorSpec(name=arg.name, dtype=_ORT_TYPES.get(arg.type, arg.type), shape=shape)

    return tuple(spec(a) for a in session.get_inputs()), tuple(spec(a) for a in session.get_outputs())


def opset_of(model: Any) -> int:
    """The default-domain opset an ONNX ModelProto was exported with."""
    return max((o.version for o in model.opset_import if o.domain in ("", "ai.onnx")), default=0)
