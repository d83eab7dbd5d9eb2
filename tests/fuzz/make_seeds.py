#!/usr/bin/python3
"""Writes the binary seed inputs of corpus/ (GLB, glTF with data: URIs, protobuf requests).

The text seeds (OBJ, configs, task lists) are written by hand. Run from anywhere:
  tests/fuzz/make_seeds.py   (Debian python3 with python3-protobuf, and protoc)
"""
import base64
import json
import os
import struct
import subprocess
import sys
import tempfile
import zlib

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))


def write(name, data):
    path = os.path.join(HERE, "corpus", name)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())


def png_2x2():
    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))
    rows = b"\x00\xff\x00\x00\x00\xff\x00" + b"\x00\x00\x00\xff\xff\xff\xff"
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 2, 2, 8, 2, 0, 0, 0)) +
            chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b""))


def triangle_gltf(textured):
    """A triangle (positions, uvs, u16 indices) under a translated node; its buffer bytes."""
    positions = struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0)
    uvs = struct.pack("<6f", 0, 0, 1, 0, 0, 1)
    indices = struct.pack("<3H", 0, 1, 2) + b"\x00\x00"
    data = positions + uvs + indices
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"children": [1], "translation": [0, 0, 1]}, {"mesh": 0, "scale": [2, 2, 2]}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2, "mode": 4}]}],
        "buffers": [{"byteLength": len(data)}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36},
                        {"buffer": 0, "byteOffset": 36, "byteLength": 24},
                        {"buffer": 0, "byteOffset": 60, "byteLength": 6}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]},
            {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC2"},
            {"bufferView": 2, "componentType": 5123, "count": 3, "type": "SCALAR"}],
    }
    if textured:
        doc["meshes"][0]["primitives"][0]["material"] = 0
        doc["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0},
                                                      "baseColorFactor": [1, 0.5, 0.5, 1]}}]
        doc["textures"] = [{"source": 0}]
        doc["images"] = [{"uri": "data:image/png;base64," + base64.b64encode(png_2x2()).decode()}]
    return doc, data


def gltf_seeds():
    doc, data = triangle_gltf(textured=True)
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(data).decode()
    write("gltf/triangle_textured.gltf", json.dumps(doc, indent=1))
    doc, data = triangle_gltf(textured=False)
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(data).decode()
    write("gltf/triangle.gltf", json.dumps(doc))
    # GLB: header, JSON chunk (space padded), BIN chunk (zero padded).
    doc, data = triangle_gltf(textured=False)
    text = json.dumps(doc, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    data += b"\x00" * (-len(data) % 4)
    body = struct.pack("<I4s", len(text), b"JSON") + text + struct.pack("<I4s", len(data), b"BIN\x00") + data
    write("gltf/triangle.glb", b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body)


def proto_modules():
    out = tempfile.mkdtemp()
    proto = os.path.join(ROOT, "proto")
    subprocess.run(["protoc", "-I" + proto, "--python_out=" + out,
                    os.path.join(proto, "paintbrush/v1/tensor.proto"),
                    os.path.join(proto, "paintbrush/v1/scorer.proto"),
                    os.path.join(proto, "paintbrush/v1/renderer.proto")], check=True)
    sys.path.insert(0, out)
    from paintbrush.v1 import renderer_pb2, scorer_pb2, tensor_pb2
    return scorer_pb2, renderer_pb2, tensor_pb2


def tensor(pb, shape, dtype, scale=1.0):
    t = pb.Tensor(shape=shape, dtype=dtype)
    n = 1
    for d in shape:
        n *= d
    values = [scale * (i % 17) / 16 for i in range(n)]
    t.data = struct.pack("<%df" % n, *values) if dtype == pb.FLOAT32 else struct.pack("<%de" % n, *values)
    return t


def request_seeds():
    s, r, tp = proto_modules()
    one = s.ScoreRequest(id="seed", stage=1, t=[500], prompt="a 3d render of a gray creature with red tail",
                         noise_seeds=[7])
    one.images.CopyFrom(tensor(tp, [1, 3, 4, 4], tp.FLOAT32))
    write("score_request/stage1_float32.pb", one.SerializeToString())
    two = s.ScoreRequest(stage=2, t=[10, 900], s=[100, 200], prompt="a blue striped creature", noise_seeds=[1, 2],
                         response_dtype=tp.FLOAT16)
    two.images.CopyFrom(tensor(tp, [2, 3, 8, 8], tp.FLOAT16))
    two.lower_images.CopyFrom(tensor(tp, [2, 3, 4, 4], tp.FLOAT16))
    write("score_request/stage2_float16.pb", two.SerializeToString())
    bad = s.ScoreRequest(stage=1, t=[1000], prompt="x", noise_seeds=[1])
    bad.images.CopyFrom(tensor(tp, [1, 3, 4, 4], tp.FLOAT32, scale=2.0))  # pixels over 1, t out of range
    bad.images.data = bad.images.data[:-4]  # and one float short
    write("score_request/near_valid.pb", bad.SerializeToString())

    render = r.RenderRequest(edit_id="e", step=3)
    render.cameras.add(eye=[0, 0, 2.5], target=[0, 0, 0], up=[0, 1, 0], fov_y_deg=40)
    render.cameras.add(eye=[2, 1, 0], target=[0, 0.1, 0], up=[0, 1, 0], fov_y_deg=179.5)
    write("renderer_request/render_two_cameras.pb", render.SerializeToString())
    apply = r.ApplyRequest(edit_id="e", step=3, update_localization=True, update_texture=True)
    branch = apply.gradients.add(branch=0)
    branch.stages.add()  # a stage that sent nothing
    branch.stages.add().CopyFrom(tensor(tp, [1, 3, 8, 8], tp.FLOAT32))
    apply.gradients.add(branch=1).stages.add().CopyFrom(tensor(tp, [1, 3, 4, 4], tp.FLOAT16))
    write("renderer_request/apply_gradients.pb", apply.SerializeToString())
    twice = r.ApplyRequest(edit_id="e", step=0)
    twice.gradients.add(branch=2)
    twice.gradients.add(branch=2)
    write("renderer_request/apply_branch_twice.pb", twice.SerializeToString())


if __name__ == "__main__":
    gltf_seeds()
    request_seeds()
