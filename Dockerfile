# syntax=docker/dockerfile:1
# One image for every Paintbrush process: `paintbrush scorer | renderer | coordinator | edit`.
#   docker build -t paintbrush:0.1.0 .                              CPU, Debian's LibTorch
#   docker build --target runtime-cuda -t paintbrush:0.1.0-cuda .   scorers on NVIDIA GPUs
# The CUDA image links PyTorch's own CUDA LibTorch (LIBTORCH_URL below) instead of Debian's
# CPU-only one; k8s/overlays/gpu runs its scorers from it with device=cuda:0. Deployment:
# k8s/ and docs/kubernetes.md ("The GPU image" says what has and has not been built).
# BASE and RUNTIME_BASE exist so tools/image-test can build against a local debootstrap root.
ARG BASE=debian:bookworm
ARG RUNTIME_BASE=debian:bookworm-slim

# --- toolchain: the development packages, exactly as tools/setup installs them ---------------
FROM ${BASE} AS toolchain
WORKDIR /src
# tools/setup is the one list of packages, so the image and a developer machine cannot drift.
COPY tools/setup tools/setup
RUN tools/setup && rm -rf /var/lib/apt/lists/*

# --- build: the CPU binary ---------------------------------------------------------------------
FROM toolchain AS build
# .git comes along so paintbrush_build_info carries the commit (see .dockerignore).
COPY . .
RUN tools/build paintbrush

# --- runtime: the shared libraries the binary links, nothing to compile with -----------------
FROM ${RUNTIME_BASE} AS runtime
# tests/k8s/check_manifests.py checks that this list covers every library the binary and the
# sentencepiece shim need (readelf + dpkg on a development machine).
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      libabsl20220623 \
      libgrpc++1.51 \
      libgrpc29 \
      libprotobuf32 \
      libprometheus-cpp-core1.0 \
      libprometheus-cpp-pull1.0 \
      libtorch1.13 \
      libopenblas0-openmp \
      libopenexr-3-1-30 \
      libtinygltf2d \
      libmeshoptimizer2d \
      libstb0 \
      libyaml-cpp0.7 \
      libsentencepiece0 \
      libsqlite3-0 \
      tini \
 && rm -rf /var/lib/apt/lists/*
# A fixed numeric uid, so Kubernetes can verify runAsNonRoot (k8s/ sets the same ids).
RUN groupadd --system --gid 10001 paintbrush \
 && useradd --system --uid 10001 --gid 10001 --home-dir /nonexistent --no-create-home \
      --shell /usr/sbin/nologin paintbrush
# The shim must sit next to the binary (docs/torchscript-backend.md).
COPY --from=build /src/build/paintbrush /src/build/libpb_sentencepiece_shim.so /usr/local/bin/
# The tiny prior's committed weights: scorer type tiny finds them through PB_TINY_PRIOR.
COPY --from=build /src/scorer/models/tiny /usr/local/share/paintbrush/tiny
ENV PB_TINY_PRIOR=/usr/local/share/paintbrush/tiny
USER 10001:10001
WORKDIR /tmp
# tini as PID 1 forwards SIGTERM (drain) and reaps children.
ENTRYPOINT ["/usr/bin/tini", "--", "/usr/local/bin/paintbrush"]
CMD ["--help"]

# --- build-cuda: the same sources against PyTorch's CUDA LibTorch ------------------------------
# PyTorch's cxx11-ABI LibTorch zip, the ABI of Debian's gRPC, protobuf and abseil. (The libtorch
# inside the official pytorch/pytorch CUDA images is the pre-cxx11 ABI of the pip/conda wheels,
# which cannot link against them.) LIBTORCH_URL may also be a path inside the build context.
# tools/fetch-libtorch refuses a CPU-only LibTorch, so this target never falls back to the CPU.
FROM toolchain AS build-cuda
ARG LIBTORCH_URL=https://download.pytorch.org/libtorch/cu117/libtorch-cxx11-abi-shared-with-deps-1.13.1%2Bcu117.zip
COPY . .
# Debian's headers and CMake files would shadow the other LibTorch's; its .so files stay for
# python3-torch.
RUN DEBIAN_FRONTEND=noninteractive apt-get purge -y libtorch-dev \
 && tools/fetch-libtorch "$LIBTORCH_URL" /opt/libtorch \
 && cmake -S . -B build-cuda -G Ninja -DCMAKE_BUILD_TYPE=Release -DPB_LIBTORCH_DIR=/opt/libtorch \
      -DPB_REQUIRE_CUDA=ON -DPB_BUILD_TESTS=OFF -DPB_BUILD_BENCH=OFF \
 && cmake --build build-cuda --target paintbrush pb_sentencepiece_shim

# --- runtime-cuda: the runtime stage's libraries, less Debian's LibTorch, plus CUDA LibTorch --
# The NVIDIA driver (libcuda.so.1) comes from the node through the NVIDIA container toolkit; the
# CUDA runtime, cuBLAS and cuDNN come inside the LibTorch zip ("with-deps").
FROM ${RUNTIME_BASE} AS runtime-cuda
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      libabsl20220623 \
      libgrpc++1.51 \
      libgrpc29 \
      libprotobuf32 \
      libprometheus-cpp-core1.0 \
      libprometheus-cpp-pull1.0 \
      libgomp1 \
      libopenexr-3-1-30 \
      libtinygltf2d \
      libmeshoptimizer2d \
      libstb0 \
      libyaml-cpp0.7 \
      libsentencepiece0 \
      libsqlite3-0 \
      tini \
 && rm -rf /var/lib/apt/lists/*
RUN groupadd --system --gid 10001 paintbrush \
 && useradd --system --uid 10001 --gid 10001 --home-dir /nonexistent --no-create-home \
      --shell /usr/sbin/nologin paintbrush
# The binary's RUNPATH names /opt/libtorch/lib.
COPY --from=build-cuda /opt/libtorch/lib /opt/libtorch/lib
COPY --from=build-cuda /src/build-cuda/paintbrush /src/build-cuda/libpb_sentencepiece_shim.so /usr/local/bin/
COPY --from=build-cuda /src/scorer/models/tiny /usr/local/share/paintbrush/tiny
ENV PB_TINY_PRIOR=/usr/local/share/paintbrush/tiny \
    NVIDIA_VISIBLE_DEVICES=all \
    NVIDIA_DRIVER_CAPABILITIES=compute,utility
USER 10001:10001
WORKDIR /tmp
ENTRYPOINT ["/usr/bin/tini", "--", "/usr/local/bin/paintbrush"]
CMD ["--help"]

# --- default: `docker build .` is the CPU image ------------------------------------------------
FROM runtime AS default
