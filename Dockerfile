# syntax=docker/dockerfile:1
# One image for every Paintbrush process: `paintbrush scorer | renderer | coordinator | edit`.
#   docker build -t paintbrush:0.1.0 .
# Deployment: k8s/ and docs/kubernetes.md.

# --- build: the development toolchain, exactly as tools/setup installs it ---------------------
FROM debian:bookworm AS build
WORKDIR /src
# tools/setup is the one list of packages, so the image and a developer machine cannot drift.
COPY tools/setup tools/setup
RUN tools/setup && rm -rf /var/lib/apt/lists/*
# .git comes along so paintbrush_build_info carries the commit (see .dockerignore).
COPY . .
RUN tools/build paintbrush

# --- runtime: the shared libraries the binary links, nothing to compile with -----------------
FROM debian:bookworm-slim AS runtime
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
