#!/usr/bin/python3
"""Writes tiny stand-in DeepFloyd IF model folders for the `torchscript` scorer backend.

    /usr/bin/python3 tools/make_standin_models.py OUT_DIR

OUT_DIR receives three model folders in the format of docs/torchscript-backend.md and a
reference folder that the C++ tests compare against:

  stage1/       IF-I stand-in: unet.pt (sample [B,3,64,64], timestep [B], encoder_hidden_states
                [B,77,D]) -> [B,6,64,64], text_encoder.pt, tokenizer.model, manifest.json
  stage2/       IF-II stand-in: unet.pt (sample [B,6,256,256] = concat(x_t, z_s), timestep [B],
                encoder_hidden_states [B,77,D], class_labels [B]) -> [B,6,256,256]; its manifest
                has no z_s_order, so it gets IF's (upsample, then noise at 256^2)
  stage1_fp16/  stage1 with float16 weights (manifest dtype "float16")
  reference/    fixed requests, their renders (raw little-endian float32), the residuals Python
                computes for them, token ids and text embeddings (see _write_reference)

The networks are small (about 50k parameters) and seeded, with the ingredients of
the real UNets: sinusoidal time embedding, GroupNorm residual blocks, cross-attention over the
text tokens, and for stage 2 a class embedding of the noise level s. The tokenizer is a
sentencepiece unigram model trained here with spm_train on prompts built from the paper's
templates; it keeps T5's special ids (pad 0, eos 1, unk 2).

The reference residuals are computed independently of the C++ code: the counter-based noise of
common/rng.h (SplitMix64, HashCombine, Box-Muller) and the cosine schedule of
scorer/noise_schedule.cc are re-implemented here with 64-bit integer arithmetic, so the noise is
bit-identical to the C++ FillNormal.

Needs /usr/bin/python3 with Debian's python3-torch and python3-sentencepiece, and spm_train
(package sentencepiece); tools/setup installs them.
"""

import argparse
import copy
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile

try:
    import numpy as np
    import sentencepiece as spm
    import torch
    import torch.nn.functional as F
    from torch import nn
except ImportError as error:
    sys.exit(f"make_standin_models.py: {error}. Run tools/setup, and use /usr/bin/python3 "
             "(python3-torch, python3-sentencepiece)")

TEXT_DIM = 32
MAX_LENGTH = 77
VOCAB_SIZE = 200
NUM_TIMESTEPS = 1000
GUIDANCE_SCALE = 20.0
NOISE_T, NOISE_S = 1, 2  # NoiseStream of scorer/cascade_stage.h

# Prompt words of the paper's examples and the project's demos, for the tokenizer corpus.
OBJECTS = ["cow", "horse", "dog", "cat", "goat", "camel", "bunny", "dragon", "creature",
           "person", "statue", "lamp", "chair", "vase", "teapot", "guitar", "owl", "fox",
           "elephant", "giraffe", "lion", "bear", "frog", "turtle", "shoe", "bottle"]
EDITS = ["necklace", "chain link necklace", "hat", "top hat", "crown", "scarf", "belt",
         "glasses", "sunglasses", "boots", "saddle", "helmet", "shirt", "tail", "bow tie",
         "headphones", "backpack", "collar", "cape", "earrings", "mask", "gloves"]
STYLES = ["gold", "silver", "yellow", "red", "blue", "green", "pink", "purple", "orange",
          "black", "white", "brown", "gray", "tiger stripe", "polka dot", "rainbow", "wooden",
          "marble", "leather", "denim", "knitted", "metallic", "cactus", "floral", "plaid"]
PREFIXES = ["", "a ", "an "]

# The fixed requests of the reference (stage 1 at 64, stage 2 at 256 over 64).
PROMPT = "a 3d render of a gray cow with gold chain link necklace"
STAGE1_T, STAGE1_SEEDS = [500, 731], [1000, 0xDEADBEEFCAFEF00D]
STAGE2_T, STAGE2_S, STAGE2_SEEDS = [400, 950], [250, 20], [7, 2**64 - 1]
TOKEN_PROMPTS = [PROMPT, "", "  A 3D Render of a GRAY Horse with a Gold Crown  ",
                 "zebra with qqq umbrella ☂", " ".join(["a gold crown"] * 40)]


# ---- counter-based noise, bit-exact with common/rng.h ----

U64 = np.uint64


def _splitmix64(x):
    x = x + U64(0x9E3779B97F4A7C15)
    x = (x ^ (x >> U64(30))) * U64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> U64(27))) * U64(0x94D049BB133111EB)
    return x ^ (x >> U64(31))


def _hash_combine(h, v):
    return _splitmix64(h ^ _splitmix64(v + U64(0x632BE59BD9B4E019)))


def _unit_uniform(bits):
    return ((bits >> U64(11)).astype(np.float64) + 0.5) * (1.0 / 9007199254740992.0)


def fill_normal(key, stream, n):
    """FillNormal(key, stream, out, n) of common/rng.h: n float32 standard normals."""
    with np.errstate(over="ignore"):
        base = _hash_combine(np.array([key], dtype=U64), np.array([stream], dtype=U64))
        pair = np.arange((n + 1) // 2, dtype=U64)
        u1 = _unit_uniform(_splitmix64(base ^ ((U64(2) * pair + U64(1)) * U64(0xD1B54A32D192ED03))))
        u2 = _unit_uniform(_splitmix64(base ^ ((U64(2) * pair + U64(2)) * U64(0xABC98388FB8FAC03))))
    # libm through the math module, as std::log/std::cos/std::sin in C++.
    out = np.empty(2 * len(pair), dtype=np.float64)
    for i, (a, b) in enumerate(zip(u1.tolist(), u2.tolist())):
        r = math.sqrt(-2.0 * math.log(a))
        out[2 * i] = r * math.cos(6.283185307179586 * b)
        out[2 * i + 1] = r * math.sin(6.283185307179586 * b)
    return torch.from_numpy(out[:n].astype(np.float32))


def cosine_alphas_cumprod(num_timesteps):
    """CosineSchedule of scorer/noise_schedule.cc (diffusers' squaredcos_cap_v2), in double."""
    def alpha_bar(u):
        c = math.cos((u + 0.008) / 1.008 * math.pi / 2)
        return c * c
    cumprod, product = [], 1.0
    for i in range(num_timesteps):
        ratio = alpha_bar((i + 1) / num_timesteps) / alpha_bar(i / num_timesteps)
        product *= 1.0 - min(1.0 - ratio, 0.999)
        cumprod.append(product)
    return cumprod


def add_noise(abar, x, eps):
    """AddNoise: float(sqrt(abar) x + sqrt(1 - abar) eps), evaluated in double."""
    return (math.sqrt(abar) * x.double() + math.sqrt(1.0 - abar) * eps.double()).float()


# ---- stand-in networks ----

def timestep_embedding(t: torch.Tensor, dim: int) -> torch.Tensor:
    half = dim // 2
    freqs = torch.exp(-math.log(10000.0) * torch.arange(half, dtype=torch.float32) / half)
    args = t.float()[:, None] * freqs[None, :]
    return torch.cat([torch.cos(args), torch.sin(args)], dim=1)


class ResBlock(nn.Module):
    def __init__(self, channels: int, emb_dim: int):
        super().__init__()
        self.norm1 = nn.GroupNorm(4, channels)
        self.conv1 = nn.Conv2d(channels, channels, 3, padding=1)
        self.emb = nn.Linear(emb_dim, channels)
        self.norm2 = nn.GroupNorm(4, channels)
        self.conv2 = nn.Conv2d(channels, channels, 3, padding=1)

    def forward(self, h: torch.Tensor, emb: torch.Tensor) -> torch.Tensor:
        y = self.conv1(F.silu(self.norm1(h))) + self.emb(emb)[:, :, None, None]
        return h + self.conv2(F.silu(self.norm2(y)))


class CrossAttention(nn.Module):
    def __init__(self, channels: int, text_dim: int):
        super().__init__()
        self.norm = nn.GroupNorm(4, channels)
        self.q = nn.Linear(channels, channels)
        self.k = nn.Linear(text_dim, channels)
        self.v = nn.Linear(text_dim, channels)
        self.out = nn.Linear(channels, channels)
        self.scale = 1.0 / math.sqrt(channels)

    def forward(self, h: torch.Tensor, text: torch.Tensor) -> torch.Tensor:
        b, c, height, width = h.shape
        x = self.norm(h).flatten(2).transpose(1, 2)
        attn = torch.softmax(self.q(x) @ self.k(text).transpose(1, 2) * self.scale, dim=-1)
        y = self.out(attn @ self.v(text)).transpose(1, 2).reshape(b, c, height, width)
        return h + y


class UNetCore(nn.Module):
    """Two levels with a skip; `stem_stride` 2 halves the work at 256^2."""

    def __init__(self, in_channels: int, text_dim: int, width: int, emb_dim: int,
                 stem_stride: int):
        super().__init__()
        self.conv_in = nn.Conv2d(in_channels, width, 3, stride=stem_stride, padding=1)
        self.block1 = ResBlock(width, emb_dim)
        self.down = nn.Conv2d(width, 2 * width, 3, stride=2, padding=1)
        self.block2 = ResBlock(2 * width, emb_dim)
        self.attn = CrossAttention(2 * width, text_dim)
        self.up = nn.ConvTranspose2d(2 * width, width, 4, stride=2, padding=1)
        self.norm_out = nn.GroupNorm(4, 2 * width)
        if stem_stride == 1:
            self.conv_out = nn.Conv2d(2 * width, 6, 3, padding=1)
        else:
            self.conv_out = nn.ConvTranspose2d(2 * width, 6, 4, stride=2, padding=1)

    def forward(self, sample: torch.Tensor, emb: torch.Tensor,
                text: torch.Tensor) -> torch.Tensor:
        h1 = self.block1(self.conv_in(sample), emb)
        h2 = self.attn(self.block2(self.down(h1), emb), text)
        h = torch.cat([self.up(h2), h1], dim=1)
        return self.conv_out(F.silu(self.norm_out(h)))


class TimeEmbedding(nn.Module):
    def __init__(self, proj_dim: int, emb_dim: int):
        super().__init__()
        self.proj_dim = proj_dim
        self.linear1 = nn.Linear(proj_dim, emb_dim)
        self.linear2 = nn.Linear(emb_dim, emb_dim)

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        return self.linear2(F.silu(self.linear1(timestep_embedding(t, self.proj_dim))))


class StageOneUNet(nn.Module):
    """IF-I signature: (sample [B,3,R,R], timestep [B], encoder_hidden_states [B,77,D])."""

    def __init__(self, text_dim: int):
        super().__init__()
        self.time_embedding = TimeEmbedding(32, 64)
        self.core = UNetCore(3, text_dim, 16, 64, stem_stride=1)

    def forward(self, sample: torch.Tensor, timestep: torch.Tensor,
                encoder_hidden_states: torch.Tensor) -> torch.Tensor:
        return self.core(sample, self.time_embedding(timestep), encoder_hidden_states)


class SuperResUNet(nn.Module):
    """IF-II signature: (sample [B,6,R,R], timestep [B], encoder_hidden_states [B,77,D],
    class_labels [B] = noise level s of the upsampled lower image)."""

    def __init__(self, text_dim: int):
        super().__init__()
        self.time_embedding = TimeEmbedding(32, 64)
        self.class_embedding = TimeEmbedding(32, 64)
        self.core = UNetCore(6, text_dim, 16, 64, stem_stride=2)

    def forward(self, sample: torch.Tensor, timestep: torch.Tensor,
                encoder_hidden_states: torch.Tensor, class_labels: torch.Tensor) -> torch.Tensor:
        emb = self.time_embedding(timestep) + self.class_embedding(class_labels)
        return self.core(sample, emb, encoder_hidden_states)


class RMSNorm(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        self.weight = nn.Parameter(1.0 + 0.1 * torch.randn(dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.weight * x * torch.rsqrt(x.pow(2).mean(-1, keepdim=True) + 1e-6)


class StandInT5Encoder(nn.Module):
    """T5EncoderModel signature: (input_ids [B,L] int64, attention_mask [B,L] int64) ->
    last_hidden_state [B,L,D]; one pre-norm self-attention layer with a padding mask."""

    def __init__(self, vocab_size: int, dim: int, max_length: int):
        super().__init__()
        self.embed = nn.Embedding(vocab_size, dim)
        self.position = nn.Parameter(0.1 * torch.randn(max_length, dim))
        self.norm1 = RMSNorm(dim)
        self.qkv = nn.Linear(dim, 3 * dim, bias=False)
        self.proj = nn.Linear(dim, dim, bias=False)
        self.norm2 = RMSNorm(dim)
        self.ff1 = nn.Linear(dim, 2 * dim, bias=False)
        self.ff2 = nn.Linear(2 * dim, dim, bias=False)
        self.final_norm = RMSNorm(dim)
        self.scale = 1.0 / math.sqrt(dim)

    def forward(self, input_ids: torch.Tensor, attention_mask: torch.Tensor) -> torch.Tensor:
        h = self.embed(input_ids) + self.position[: input_ids.shape[1]]
        q, k, v = self.qkv(self.norm1(h)).chunk(3, dim=-1)
        scores = q @ k.transpose(1, 2) * self.scale
        scores = scores.masked_fill(attention_mask[:, None, :] == 0, -1e9)
        h = h + self.proj(torch.softmax(scores, dim=-1) @ v)
        h = h + self.ff2(F.relu(self.ff1(self.norm2(h))))
        return self.final_norm(h)


# ---- tokenizer ----

def _corpus_lines():
    lines = []
    for obj in OBJECTS:
        for edit in EDITS:
            for i, style in enumerate(STYLES):
                prefix = PREFIXES[(len(obj) + i) % len(PREFIXES)]
                lines.append(f"a 3d render of a gray {obj} with {prefix}yellow {edit}")
                lines.append(f"a 3d render of a gray {obj} with {prefix}{style} {edit}")
                lines.append(f"a 3d render of a {obj} with {prefix}yellow {edit}")
    return sorted(set(lines))


def train_tokenizer(work_dir, model_path):
    spm_train = shutil.which("spm_train")
    if spm_train is None:
        sys.exit("make_standin_models.py: spm_train not found. Run tools/setup (package "
                 "sentencepiece)")
    corpus = os.path.join(work_dir, "corpus.txt")
    with open(corpus, "w", encoding="utf-8") as f:
        f.write("\n".join(_corpus_lines()) + "\n")
    prefix = os.path.join(work_dir, "tokenizer")
    # T5's special ids: pad 0, eos 1, unk 2, no bos.
    command = [spm_train, f"--input={corpus}", f"--model_prefix={prefix}",
               f"--vocab_size={VOCAB_SIZE}", "--model_type=unigram", "--hard_vocab_limit=false",
               "--character_coverage=1.0", "--pad_id=0", "--eos_id=1", "--unk_id=2",
               "--bos_id=-1", "--num_threads=1", "--minloglevel=2"]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        sys.exit(f"make_standin_models.py: spm_train failed:\n{result.stderr[-2000:]}")
    shutil.move(prefix + ".model", model_path)


def tokenize(sp, prompt, max_length=MAX_LENGTH):
    """diffusers' IF preprocessing: lower + strip, T5 tokenizer with truncation, EOS, padding."""
    ids = sp.encode(prompt.lower().strip())[: max_length - 1] + [sp.eos_id()]
    mask = [1] * len(ids) + [0] * (max_length - len(ids))
    return ids + [0] * (max_length - len(ids)), mask


def encode_text(encoder, sp, prompt):
    ids, mask = tokenize(sp, prompt)
    with torch.no_grad():
        return encoder(torch.tensor([ids]), torch.tensor([mask]))[0]


# ---- folders ----

def write_manifest(folder, stage, resolution, lower_resolution, dtype, model_id):
    manifest = {"stage": stage, "resolution": resolution, "lower_resolution": lower_resolution,
                "schedule": "cosine", "num_timesteps": NUM_TIMESTEPS, "dtype": dtype,
                "guidance_scale": GUIDANCE_SCALE, "text_dim": TEXT_DIM,
                "max_length": MAX_LENGTH, "model_id": model_id}
    with open(os.path.join(folder, "manifest.json"), "w", encoding="utf-8") as f:
        json.dump(manifest, f, indent=2)
        f.write("\n")


def write_folder(out_dir, name, unet, encoder, tokenizer_path, manifest_args):
    folder = os.path.join(out_dir, name)
    os.makedirs(folder)
    torch.jit.script(unet).save(os.path.join(folder, "unet.pt"))
    torch.jit.script(encoder).save(os.path.join(folder, "text_encoder.pt"))
    shutil.copyfile(tokenizer_path, os.path.join(folder, "tokenizer.model"))
    write_manifest(folder, *manifest_args)
    return folder


def load_modules(folder):
    unet = torch.jit.load(os.path.join(folder, "unet.pt")).float().eval()
    encoder = torch.jit.load(os.path.join(folder, "text_encoder.pt")).float().eval()
    return unet, encoder


def smooth_renders(batch, resolution, phase):
    """Deterministic renders in [0.1, 0.9]."""
    y, x = torch.meshgrid(torch.arange(resolution, dtype=torch.float64),
                          torch.arange(resolution, dtype=torch.float64), indexing="ij")
    images = torch.empty(batch, 3, resolution, resolution, dtype=torch.float64)
    for b in range(batch):
        for c in range(3):
            u = (x + 0.5) / resolution
            v = (y + 0.5) / resolution
            images[b, c] = 0.5 + 0.4 * torch.sin(6.0 * u * (c + 1) + 4.0 * v + phase + 1.3 * b)
    return images.float()


def make_z_s(abar, lower, res, s, seeds, order):
    """z_s at res x res from the renders `lower` in [0, 1], in the manifest's z_s_order."""
    low = lower.shape[-1]
    x_low = 2 * lower - 1
    if order == "upsample_then_noise":
        # DeepFloyd IF's: upsample the clean image, then fresh noise at res x res.
        up = F.interpolate(x_low, size=(res, res), mode="bilinear", align_corners=True)
        return torch.stack([add_noise(abar[s[b]], up[b],
                                      fill_normal(seeds[b], NOISE_S, up[b].numel())
                                      .view(3, res, res)) for b in range(len(seeds))])
    z_s = torch.stack([add_noise(abar[s[b]], x_low[b],
                                 fill_normal(seeds[b], NOISE_S, x_low[b].numel())
                                 .view(3, low, low)) for b in range(len(seeds))])
    return F.interpolate(z_s, size=(res, res), mode="bilinear", align_corners=False)


def residual(unet, encoder, sp, stage, images, t, seeds, guidance_scale, lower=None, s=None,
             order="upsample_then_noise"):
    """The backend's residual eps_hat - eps_t, computed from scratch."""
    abar = cosine_alphas_cumprod(NUM_TIMESTEPS)
    batch, _, res, _ = images.shape
    x = 2 * images - 1
    eps = torch.stack([fill_normal(seed, NOISE_T, x[0].numel()).view(3, res, res)
                       for seed in seeds])
    sample = torch.stack([add_noise(abar[t[b]], x[b], eps[b]) for b in range(batch)])
    inputs_t = torch.tensor(t + t, dtype=torch.int64)
    extra = []
    if stage == 2:
        sample = torch.cat([sample, make_z_s(abar, lower, res, s, seeds, order)], dim=1)
        extra = [torch.tensor(s + s, dtype=torch.int64)]
    text = encode_text(encoder, sp, PROMPT)
    uncond = encode_text(encoder, sp, "")
    hidden = torch.cat([text.expand(batch, -1, -1), uncond.expand(batch, -1, -1)])
    with torch.no_grad():
        out = unet(torch.cat([sample, sample]), inputs_t, hidden, *extra).float()[:, :3]
    eps_text, eps_uncond = out[:batch], out[batch:]
    eps_hat = eps_text + guidance_scale * (eps_text - eps_uncond)
    return eps_hat - eps, eps


def save_raw(path, tensor):
    tensor.contiguous().numpy().astype("<f4").tofile(path)


def _write_reference(out_dir, folders, sp):
    """reference/: requests.txt (key value lines), *.f32 raw tensors, tokens.txt."""
    ref = os.path.join(out_dir, "reference")
    os.makedirs(ref)
    lines = [f"text_dim {TEXT_DIM}", f"max_length {MAX_LENGTH}", f"prompt {PROMPT}"]

    unet, encoder = load_modules(folders["stage1"])
    images = smooth_renders(2, 64, 0.0)
    save_raw(os.path.join(ref, "stage1_images.f32"), images)
    for g in (GUIDANCE_SCALE, 0.0):
        r, eps = residual(unet, encoder, sp, 1, images, STAGE1_T, STAGE1_SEEDS, g)
        save_raw(os.path.join(ref, f"stage1_residual_g{g:g}.f32"), r)
    save_raw(os.path.join(ref, "stage1_eps_t.f32"), eps)
    save_raw(os.path.join(ref, "text_embedding.f32"), encode_text(encoder, sp, PROMPT))
    save_raw(os.path.join(ref, "uncond_embedding.f32"), encode_text(encoder, sp, ""))
    lines += [f"stage1.t {' '.join(map(str, STAGE1_T))}",
              f"stage1.seeds {' '.join(map(str, STAGE1_SEEDS))}"]

    unet16, encoder16 = load_modules(folders["stage1_fp16"])
    r, _ = residual(unet16, encoder16, sp, 1, images, STAGE1_T, STAGE1_SEEDS, GUIDANCE_SCALE)
    save_raw(os.path.join(ref, "stage1_fp16_residual.f32"), r)

    unet, encoder = load_modules(folders["stage2"])
    images = smooth_renders(2, 256, 0.5)
    lower = F.avg_pool2d(images, 4)
    save_raw(os.path.join(ref, "stage2_images.f32"), images)
    save_raw(os.path.join(ref, "stage2_lower_images.f32"), lower)
    for order, name in (("upsample_then_noise", "stage2_residual.f32"),
                        ("noise_then_upsample", "stage2_residual_noise_then_upsample.f32")):
        r, _ = residual(unet, encoder, sp, 2, images, STAGE2_T, STAGE2_SEEDS, GUIDANCE_SCALE,
                        lower, STAGE2_S, order)
        save_raw(os.path.join(ref, name), r)
    lines += [f"stage2.t {' '.join(map(str, STAGE2_T))}",
              f"stage2.s {' '.join(map(str, STAGE2_S))}",
              f"stage2.seeds {' '.join(map(str, STAGE2_SEEDS))}"]
    with open(os.path.join(ref, "requests.txt"), "w", encoding="utf-8") as f:
        f.write("\n".join(lines) + "\n")

    # One line per prompt: number of real tokens, max_length ids, a tab, the raw prompt.
    with open(os.path.join(ref, "tokens.txt"), "w", encoding="utf-8") as f:
        for prompt in TOKEN_PROMPTS:
            ids, mask = tokenize(sp, prompt)
            f.write(f"{sum(mask)} {' '.join(map(str, ids))}\t{prompt}\n")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("out_dir", help="folder to create (must not exist or be empty)")
    args = parser.parse_args()
    os.makedirs(args.out_dir, exist_ok=True)
    if os.listdir(args.out_dir):
        sys.exit(f"make_standin_models.py: {args.out_dir} is not empty")
    torch.set_num_threads(1)

    with tempfile.TemporaryDirectory(dir=args.out_dir) as work_dir:
        tokenizer_path = os.path.join(work_dir, "tokenizer.model")
        train_tokenizer(work_dir, tokenizer_path)
        sp = spm.SentencePieceProcessor(model_file=tokenizer_path)

        torch.manual_seed(1)
        encoder = StandInT5Encoder(sp.get_piece_size(), TEXT_DIM, MAX_LENGTH).eval()
        torch.manual_seed(2)
        stage1 = StageOneUNet(TEXT_DIM).eval()
        torch.manual_seed(3)
        stage2 = SuperResUNet(TEXT_DIM).eval()
        folders = {
            "stage1": write_folder(args.out_dir, "stage1", stage1, encoder, tokenizer_path,
                                   (1, 64, 0, "float32", "standin-if-i")),
            "stage1_fp16": write_folder(args.out_dir, "stage1_fp16", copy.deepcopy(stage1).half(),
                                        copy.deepcopy(encoder).half(), tokenizer_path,
                                        (1, 64, 0, "float16", "standin-if-i-fp16")),
            "stage2": write_folder(args.out_dir, "stage2", stage2, encoder, tokenizer_path,
                                   (2, 256, 64, "float32", "standin-if-ii")),
        }
        _write_reference(args.out_dir, folders, sp)


if __name__ == "__main__":
    main()
