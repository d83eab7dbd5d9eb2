#!/usr/bin/env python3
"""Exports DeepFloyd IF to model folders for the `torchscript` scorer backend.

    python3 tools/export_deepfloyd_if.py OUT_DIR [--dtype float16|float32]
        [--compute-dtype float32|float16 --device cpu|cuda] [--stages 1|2|both]
        [--stage1-id DeepFloyd/IF-I-{M,L,XL}-v1.0] [--stage2-id DeepFloyd/IF-II-{M,L}-v1.0]

The exact command per IF stage and what each needs: docs/torchscript-backend.md ("Sizing").

NOT RUN IN THIS PROJECT. Its machines have no access to the Hugging Face Hub, no diffusers or
transformers, and not enough memory; it was written against the public diffusers
(UNet2DConditionModel, DDPMScheduler) and transformers (T5EncoderModel, T5Tokenizer) APIs and
checked only for syntax. Treat the first run as a bring-up, and read its check output.

What it does, step by step:
 1. Loads the UNets of DeepFloyd/IF-I-XL-v1.0 (stage 1) and DeepFloyd/IF-II-L-v1.0 (stage 2),
    the T5-XXL encoder and the sentencepiece tokenizer of IF-I-XL (IF-II reuses stage I's
    embeddings, as the authors' code does), from their `fp16` variant files, upcast to float32
    on the CPU. The repositories are gated: accept the licence on the Hub and log in first
    (`huggingface-cli login`).
 2. Checks that both schedulers, and IF-II's image-noising scheduler (which noises the upsampled
    low-resolution image at noise_level s), are DDPM `squaredcos_cap_v2` with 1000 steps, which
    is what the manifests declare ("schedule": "cosine"); stage 2's manifest says
    "z_s_order": "upsample_then_noise" (IF's: bilinear, align_corners=True, then noise at 256^2).
 3. Wraps each network so that forward has exactly the backend's signature:
      stage 1: (sample [B,3,64,64], timestep [B] int64, encoder_hidden_states [B,77,4096])
               -> [B,6,64,64]; the class embedding is set to None, as the authors do for IF-I;
      stage 2: (sample [B,6,256,256], timestep [B], encoder_hidden_states [B,77,4096],
               class_labels [B] int64 = noise level s) -> [B,6,256,256];
      text encoder: (input_ids [B,77] int64, attention_mask [B,77] int64)
               -> last_hidden_state [B,77,4096].
 4. Traces each wrapper with torch.jit.trace in --compute-dtype (float32 by default; a traced
    graph keeps the dtype casts it saw, so it runs in that dtype only: float32 for the CPU
    backend or a GPU in fp32, float16 for a GPU in fp16, traced on --device cuda since CPU torch
    has no half kernels), then compares the traced module with the eager one at a second batch
    size, to catch shapes the trace froze. The manifest's compute_dtype records it.
 5. With --dtype float16 (the default), stores the weights in half precision (half the disk:
    about 8.6 GB for IF-I-XL, 2.4 GB for IF-II-L, 9.5 GB for the T5 encoder); the backend
    casts them to the compute dtype when it loads them.
 6. Writes OUT_DIR/if-stage1 and OUT_DIR/if-stage2 with unet.pt, text_encoder.pt (stage 2: a
    relative symlink to stage 1's), tokenizer.model (IF's spiece.model) and manifest.json, and
    checks the backend's tokenization rule against the HF tokenizer on a few prompts.

Requirements: torch 1.13 (the C++ side is Debian's LibTorch 1.13; graphs traced by torch 2 use
operators such as scaled_dot_product_attention that 1.13 lacks, so other versions are refused
unless --any-torch), diffusers and transformers versions that still support torch 1.13,
sentencepiece, and about 64 GB of RAM (float32 copies of IF-I-XL and T5-XXL while tracing).
"""

import argparse
import json
import os
import shutil
import sys

try:
    import torch
    from torch import nn
except ImportError as error:
    sys.exit(f"export_deepfloyd_if.py needs torch 1.13: {error}")
try:
    from diffusers import DDPMScheduler, UNet2DConditionModel
    from transformers import T5EncoderModel, T5Tokenizer
except ImportError as error:
    sys.exit(f"export_deepfloyd_if.py needs diffusers, transformers, accelerate and "
             f"sentencepiece, in releases that still support torch 1.13: {error}")

STAGE1_ID = "DeepFloyd/IF-I-XL-v1.0"
STAGE2_ID = "DeepFloyd/IF-II-L-v1.0"
MAX_LENGTH = 77
GUIDANCE_SCALE = 20.0  # the authors' CSD setting for both stages
TRACE_TOLERANCE = 1e-3  # traced vs eager; main() widens it for float16
CHECK_PROMPTS = ["a 3d render of a gray cow with yellow chain link necklace",
                 "  A 3D Render of a GRAY Horse with a Gold Crown  ", ""]


class StageOneUNet(nn.Module):
    def __init__(self, unet):
        super().__init__()
        self.unet = unet

    def forward(self, sample, timestep, encoder_hidden_states):
        return self.unet(sample, timestep, encoder_hidden_states=encoder_hidden_states,
                         return_dict=False)[0]


class SuperResUNet(nn.Module):
    def __init__(self, unet):
        super().__init__()
        self.unet = unet

    def forward(self, sample, timestep, encoder_hidden_states, class_labels):
        return self.unet(sample, timestep, encoder_hidden_states=encoder_hidden_states,
                         class_labels=class_labels, return_dict=False)[0]


class TextEncoder(nn.Module):
    def __init__(self, encoder):
        super().__init__()
        self.encoder = encoder

    def forward(self, input_ids, attention_mask):
        return self.encoder(input_ids=input_ids, attention_mask=attention_mask,
                            return_dict=False)[0]


def check_scheduler(repo, subfolder="scheduler"):
    config = DDPMScheduler.from_pretrained(repo, subfolder=subfolder).config
    if config.beta_schedule != "squaredcos_cap_v2" or config.num_train_timesteps != 1000:
        sys.exit(f"{repo}/{subfolder}: {config.beta_schedule} with "
                 f"{config.num_train_timesteps} steps; the manifests assume squaredcos_cap_v2 "
                 "with 1000")


def load_unet(repo, dtype, device):
    unet = UNet2DConditionModel.from_pretrained(repo, subfolder="unet", variant="fp16",
                                                torch_dtype=torch.float16)
    return unet.to(device=device, dtype=dtype).eval()


def trace_and_check(name, module, make_inputs):
    """Traces at batch 2 and checks the traced module against eager at batch 3."""
    with torch.no_grad():
        traced = torch.jit.trace(module, make_inputs(2), check_trace=False)
        inputs = make_inputs(3)
        diff = (traced(*inputs).float() - module(*inputs).float()).abs().max().item()
    print(f"{name}: traced vs eager at batch 3: max |diff| = {diff:.3g}")
    if not diff < TRACE_TOLERANCE:
        sys.exit(f"{name}: the trace does not generalise to another batch size")
    return traced


def save(traced, path, dtype):
    traced = traced.half() if dtype == "float16" else traced.float()
    traced.cpu().save(path)
    print(f"wrote {path} ({os.path.getsize(path) / 1e9:.1f} GB)")


def write_manifest(folder, stage, resolution, lower_resolution, dtype, model_id, text_dim,
                   compute_dtype):
    manifest = {"stage": stage, "resolution": resolution, "lower_resolution": lower_resolution,
                "schedule": "cosine", "num_timesteps": 1000, "dtype": dtype,
                "compute_dtype": compute_dtype, "guidance_scale": GUIDANCE_SCALE,
                "text_dim": text_dim, "max_length": MAX_LENGTH, "model_id": model_id}
    if stage == 2:
        manifest["z_s_order"] = "upsample_then_noise"  # diffusers' IF super-resolution pipeline
    with open(os.path.join(folder, "manifest.json"), "w", encoding="utf-8") as f:
        json.dump(manifest, f, indent=2)
        f.write("\n")


def backend_tokens(tokenizer, prompt):
    """The rule of scorer/text_encoder.cc: lower + strip, pieces[:76] + EOS, pad with 0."""
    sp = tokenizer.sp_model
    ids = sp.encode(prompt.lower().strip())[: MAX_LENGTH - 1] + [sp.eos_id()]
    return ids + [0] * (MAX_LENGTH - len(ids))


def check_tokenizer(tokenizer):
    for prompt in CHECK_PROMPTS:
        hf = tokenizer(prompt.lower().strip(), max_length=MAX_LENGTH, padding="max_length",
                       truncation=True, add_special_tokens=True).input_ids
        ours = backend_tokens(tokenizer, prompt)
        status = "ok" if hf == ours else f"MISMATCH\n  hf:   {hf}\n  ours: {ours}"
        print(f"tokenizer check {prompt!r}: {status}")


def export_text_encoder(folder, dtype, repo):
    tokenizer = T5Tokenizer.from_pretrained(repo, subfolder="tokenizer")
    check_tokenizer(tokenizer)
    shutil.copyfile(tokenizer.vocab_file, os.path.join(folder, "tokenizer.model"))
    # The backend runs T5 on the CPU in float32 whatever the UNet's device (docs/torchscript-backend.md).
    encoder = T5EncoderModel.from_pretrained(repo, subfolder="text_encoder", variant="fp16",
                                             torch_dtype=torch.float16).float().eval()
    module = TextEncoder(encoder)

    def inputs(batch):
        encoded = tokenizer([CHECK_PROMPTS[0]] * batch, max_length=MAX_LENGTH,
                            padding="max_length", truncation=True, return_tensors="pt")
        return encoded.input_ids, encoded.attention_mask

    traced = trace_and_check("text_encoder", module, inputs)
    save(traced, os.path.join(folder, "text_encoder.pt"), dtype)
    return encoder.config.d_model


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("out_dir")
    parser.add_argument("--dtype", choices=["float16", "float32"], default="float16",
                        help="storage dtype of the weights (the backend widens them to --compute-dtype on load)")
    parser.add_argument("--compute-dtype", choices=["float32", "float16"], default="float32",
                        help="dtype the UNets are traced (and will run) in; float16 needs --device cuda")
    parser.add_argument("--device", choices=["cpu", "cuda"], default="cpu",
                        help="where to trace (cuda for --compute-dtype float16)")
    parser.add_argument("--stages", choices=["1", "2", "both"], default="both",
                        help="which folders to write; each gets its own copy of the T5 encoder "
                             "unless both are written (stage 2 then links stage 1's)")
    parser.add_argument("--stage1-id", default=STAGE1_ID,
                        help="DeepFloyd/IF-I-M-v1.0, IF-I-L-v1.0 or IF-I-XL-v1.0 (default)")
    parser.add_argument("--stage2-id", default=STAGE2_ID,
                        help="DeepFloyd/IF-II-M-v1.0 or IF-II-L-v1.0 (default)")
    parser.add_argument("--any-torch", action="store_true",
                        help="allow a torch other than 1.13 (LibTorch 1.13 may not load it)")
    args = parser.parse_args()
    if not torch.__version__.startswith("1.13") and not args.any_torch:
        sys.exit(f"torch {torch.__version__}: export with torch 1.13, the LibTorch version of "
                 "the backend (or pass --any-torch)")

    if args.compute_dtype == "float16" and args.device != "cuda":
        sys.exit("--compute-dtype float16 needs --device cuda: CPU torch 1.13 has no float16 "
                 "convolution, GroupNorm or matmul kernels")
    if args.device == "cuda" and not torch.cuda.is_available():
        sys.exit("--device cuda: this torch has no usable CUDA device")
    global TRACE_TOLERANCE
    TRACE_TOLERANCE = 1e-3 if args.compute_dtype == "float32" else 5e-2
    compute = torch.float16 if args.compute_dtype == "float16" else torch.float32
    device = torch.device(args.device)
    want1, want2 = args.stages in ("1", "both"), args.stages in ("2", "both")
    stage1_dir = os.path.join(args.out_dir, "if-stage1")
    stage2_dir = os.path.join(args.out_dir, "if-stage2")
    # IF-II reuses IF-I's T5 embeddings, as the authors' code does; the encoder comes from IF-I.
    check_scheduler(args.stage1_id)
    if want2:
        check_scheduler(args.stage2_id)
        check_scheduler(args.stage2_id, "image_noising_scheduler")
    for want, folder in ((want1, stage1_dir), (want2, stage2_dir)):
        if want:
            os.makedirs(folder, exist_ok=False)

    text_folder = stage1_dir if want1 else stage2_dir
    text_dim = export_text_encoder(text_folder, args.dtype, args.stage1_id)
    if want1 and want2:
        os.symlink(os.path.join("..", "if-stage1", "text_encoder.pt"),
                   os.path.join(stage2_dir, "text_encoder.pt"))
        shutil.copyfile(os.path.join(stage1_dir, "tokenizer.model"),
                        os.path.join(stage2_dir, "tokenizer.model"))

    def randn(*shape):
        return torch.randn(*shape).to(device=device, dtype=compute)

    def steps(b, value):
        return torch.full((b,), value, dtype=torch.int64, device=device)

    if want1:
        unet = load_unet(args.stage1_id, compute, device)
        unet.class_embedding = None  # as the authors' CSD does for IF-I
        traced = trace_and_check(
            "stage 1 unet", StageOneUNet(unet),
            lambda b: (randn(b, 3, 64, 64), steps(b, 500), randn(b, MAX_LENGTH, text_dim)))
        save(traced, os.path.join(stage1_dir, "unet.pt"), args.dtype)
        write_manifest(stage1_dir, 1, 64, 0, args.dtype, args.stage1_id, text_dim,
                       args.compute_dtype)
        del unet, traced

    if want2:
        unet = load_unet(args.stage2_id, compute, device)
        traced = trace_and_check(
            "stage 2 unet", SuperResUNet(unet),
            lambda b: (randn(b, 6, 256, 256), steps(b, 500), randn(b, MAX_LENGTH, text_dim),
                       steps(b, 250)))
        save(traced, os.path.join(stage2_dir, "unet.pt"), args.dtype)
        write_manifest(stage2_dir, 2, 256, 64, args.dtype, args.stage2_id, text_dim,
                       args.compute_dtype)
    print("done:", " ".join(d for w, d in ((want1, stage1_dir), (want2, stage2_dir)) if w))


if __name__ == "__main__":
    main()
