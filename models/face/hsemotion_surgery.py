"""Expose HSEmotion's penultimate features as a graph output.

EmotiEffLib's ONNX classifiers end in one Gemm (features → logits, logits = feat·Wᵀ + b); the input of that
Gemm is the 1280-d embedding (EfficientNet-B0). This adds it to the graph outputs as `embedding`:

    python -m models.face.hsemotion_surgery enet_b0_8_best_afew.onnx enet_b0_8_best_afew.embed.onnx
"""

import argparse
import sys
from pathlib import Path

import onnx
from onnx import helper

EMBEDDING_OUTPUT = "embedding"


def _final_gemm(graph: onnx.GraphProto) -> onnx.NodeProto:
    gemms = [node for node in graph.node if node.op_type == "Gemm"]
    if not gemms:
        raise ValueError("no Gemm node in the graph: expected an HSEmotion classifier ending in Gemm (feat → logits)")
    outputs = {o.name for o in graph.output}
    feeding_outputs = [node for node in gemms if node.output[0] in outputs]
    # the classifier Gemm produces a graph output; otherwise take the last Gemm in (topological) node order
    return feeding_outputs[-1] if feeding_outputs else gemms[-1]


def _feature_width(graph: onnx.GraphProto, gemm: onnx.NodeProto) -> int | str:
    weights = {init.name: init for init in graph.initializer}
    weight = weights.get(gemm.input[1])
    if weight is None:
        return "D"
    trans_b = next((a.i for a in gemm.attribute if a.name == "transB"), 0)
    return int(weight.dims[1] if trans_b else weight.dims[0])


def add_embedding_output(model: onnx.ModelProto, name: str = EMBEDDING_OUTPUT) -> onnx.ModelProto:
    """A copy of `model` whose graph also outputs the final Gemm's input, as `name` ([N, D] float32)."""
    out = onnx.ModelProto()
    out.CopyFrom(model)
    graph = out.graph
    if any(o.name == name for o in graph.output):
        return out
    gemm = _final_gemm(graph)
    features = gemm.input[0]
    if features != name:
        # an Identity gives the tensor a stable public name without renaming it inside the graph
        graph.node.append(helper.make_node("Identity", [features], [name], name=f"{name}_output"))
    width = _feature_width(graph, gemm)
    graph.output.append(helper.make_tensor_value_info(name, onnx.TensorProto.FLOAT, ["N", width]))
    onnx.checker.check_model(out)
    return out


def main(argv: list[str] | None = None) -> int:
    """CLI: read an HSEmotion ONNX file, write the copy with the `embedding` output."""
    prog = "python -m models.face.hsemotion_surgery"
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("source", type=Path, help="HSEmotion ONNX file (EmotiEffLib models/affectnet_emotions/onnx/)")
    parser.add_argument("dest", type=Path, help="where to write the model with the embedding output")
    args = parser.parse_args(argv)
    if not args.source.is_file():
        parser.error(f"{args.source}: no such file")
    onnx.save(add_embedding_output(onnx.load(str(args.source))), str(args.dest))
    print(f"wrote {args.dest} with output '{EMBEDDING_OUTPUT}'")
    return 0


if __name__ == "__main__":
    sys.exit(main())
