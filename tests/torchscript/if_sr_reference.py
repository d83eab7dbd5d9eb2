#!/usr/bin/python3
"""IF-II's stage-2 input and CSD residual as diffusers feeds DeepFloyd IF-II, on the stand-ins.

    /usr/bin/python3 tests/torchscript/if_sr_reference.py STANDIN_DIR OUT_DIR

STANDIN_DIR is a folder written by tools/make_standin_models.py (its stage2/ model and the fixed
request in reference/). OUT_DIR receives, as raw little-endian float32:

  z_s.f32       [B,3,256,256] the UNet's second input, made the way diffusers'
                IFSuperResolutionPipeline makes it: the low-resolution image in [-1, 1] is
                upsampled with F.interpolate(mode="bilinear", align_corners=True) to 256^2, then
                noised there by the image-noising scheduler (DDPMScheduler, squaredcos_cap_v2,
                1000 steps; alphas_cumprod in float32 as diffusers computes it) at
                timesteps = noise_level, per view s
  residual.f32  [B,3,256,256] eps_hat - eps_t of the authors' CSD with that input:
                UNet(cat([x_t, z_s], 1) twice, [t; t], [text; uncond], class_labels [s; s]),
                eps_hat = eps_text + 20 (eps_text - eps_uncond) on the first 3 channels

The one departure from diffusers: its noise comes from randn_tensor; here eps_s (3 x 256 x 256
per view, stream kNoiseS) and eps_t are the project's counter-based noise, which
tools/make_standin_models.py re-implements bit-exactly, so the C++ backend and this script see
the same noise. Everything else (the schedule's float32 arithmetic included) is diffusers' and
none of the C++ code.
"""

import importlib.util
import math
import os
import sys

try:
    import numpy as np
    import torch
    import torch.nn.functional as F
except ImportError as error:
    sys.exit(f"if_sr_reference.py: {error}. Run tools/setup (python3-torch)")

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))


def load_noise():
    """fill_normal and the stream ids, from the stand-in generator (bit-exact with common/rng.h)."""
    path = os.path.join(ROOT, "tools", "make_standin_models.py")
    spec = importlib.util.spec_from_file_location("make_standin_models", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.fill_normal, module.NOISE_T, module.NOISE_S


class DDPMSquaredCos:
    """DDPMScheduler(beta_schedule="squaredcos_cap_v2", num_train_timesteps=1000).add_noise:
    betas from betas_for_alpha_bar (max_beta 0.999) as float32, alphas_cumprod = cumprod(1 - betas)
    in float32, sqrt(abar_t) x + sqrt(1 - abar_t) eps with the factors in float32."""

    def __init__(self, num_train_timesteps=1000):
        def alpha_bar(u):
            return math.cos((u + 0.008) / 1.008 * math.pi / 2) ** 2
        betas = [min(1 - alpha_bar((i + 1) / num_train_timesteps) / alpha_bar(i / num_train_timesteps),
                     0.999) for i in range(num_train_timesteps)]
        self.alphas_cumprod = torch.cumprod(1.0 - torch.tensor(betas, dtype=torch.float32), dim=0)

    def add_noise(self, original, noise, timesteps):
        abar = self.alphas_cumprod.to(dtype=original.dtype)
        sqrt_alpha = (abar[timesteps] ** 0.5).flatten().view(-1, 1, 1, 1)
        sqrt_one_minus = ((1 - abar[timesteps]) ** 0.5).flatten().view(-1, 1, 1, 1)
        return sqrt_alpha * original + sqrt_one_minus * noise


def read_raw(path, shape):
    return torch.from_numpy(np.fromfile(path, dtype="<f4").reshape(shape))


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    standins, out_dir = sys.argv[1], sys.argv[2]
    os.makedirs(out_dir, exist_ok=True)
    torch.set_num_threads(1)
    fill_normal, noise_t, noise_s = load_noise()
    ref = os.path.join(standins, "reference")
    values = {}
    with open(os.path.join(ref, "requests.txt"), encoding="utf-8") as f:
        for line in f:
            key, _, value = line.rstrip("\n").partition(" ")
            values[key] = value
    t = [int(v) for v in values["stage2.t"].split()]
    s = [int(v) for v in values["stage2.s"].split()]
    seeds = [int(v) for v in values["stage2.seeds"].split()]
    batch, res, low = len(t), 256, 64
    images = read_raw(os.path.join(ref, "stage2_images.f32"), (batch, 3, res, res))
    lower = read_raw(os.path.join(ref, "stage2_lower_images.f32"), (batch, 3, low, low))
    text_dim = int(values["text_dim"])
    max_length = int(values["max_length"])
    text = read_raw(os.path.join(ref, "text_embedding.f32"), (max_length, text_dim))
    uncond = read_raw(os.path.join(ref, "uncond_embedding.f32"), (max_length, text_dim))

    scheduler = DDPMSquaredCos()  # IF-II's scheduler and image_noising_scheduler alike
    # diffusers: image = preprocess_image(...) ([-1, 1]); upscaled = F.interpolate(...);
    # noise = randn_tensor(upscaled.shape); upscaled = image_noising_scheduler.add_noise(...).
    image = 2 * lower - 1
    upscaled = F.interpolate(image, (res, res), mode="bilinear", align_corners=True)
    noise = torch.stack([fill_normal(seed, noise_s, 3 * res * res).view(3, res, res)
                         for seed in seeds])
    noise_level = torch.tensor(s, dtype=torch.int64)
    z_s = scheduler.add_noise(upscaled, noise, noise_level)

    # The authors' CSD stage 2: x_t = add_noise(x_0, eps_t, t), [text; uncond], g = 20.
    x0 = 2 * images - 1
    eps_t = torch.stack([fill_normal(seed, noise_t, 3 * res * res).view(3, res, res)
                         for seed in seeds])
    x_t = scheduler.add_noise(x0, eps_t, torch.tensor(t, dtype=torch.int64))
    unet = torch.jit.load(os.path.join(standins, "stage2", "unet.pt")).float().eval()
    model_input = torch.cat([torch.cat([x_t, z_s], dim=1)] * 2)
    hidden = torch.cat([text.expand(batch, -1, -1), uncond.expand(batch, -1, -1)])
    with torch.no_grad():
        out = unet(model_input, torch.tensor(t + t, dtype=torch.int64), hidden,
                   torch.cat([noise_level] * 2)).float()[:, :3]
    eps_text, eps_uncond = out[:batch], out[batch:]
    residual = eps_text + 20.0 * (eps_text - eps_uncond) - eps_t

    for name, tensor in (("z_s.f32", z_s), ("residual.f32", residual)):
        tensor.contiguous().numpy().astype("<f4").tofile(os.path.join(out_dir, name))
    print(f"wrote {out_dir}/z_s.f32 and residual.f32 for {batch} views")


if __name__ == "__main__":
    main()
