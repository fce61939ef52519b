# The psonn image: a release binary without debug information on a small Debian runtime.
#   podman build -t psonn:latest -f Containerfile .      (or: docker build -t psonn:latest .)
# The runtime has the Vulkan loader, so `--backend gpu` finds a GPU whose driver the container
# runtime mounts (the NVIDIA container toolkit on GPU nodes); without one psonn runs on the CPU.
FROM docker.io/library/rust:1.89-slim-bookworm AS build
WORKDIR /src
COPY . .
# No debug information, symbols stripped: the binary the image ships.
ENV CARGO_PROFILE_RELEASE_DEBUG=false CARGO_PROFILE_RELEASE_STRIP=symbols
RUN cargo build --release --locked --bin psonn

FROM docker.io/library/debian:bookworm-slim
RUN apt-get update \
    && apt-get install -y --no-install-recommends libvulkan1 ca-certificates \
    && rm -rf /var/lib/apt/lists/*
COPY --from=build /src/target/release/psonn /usr/local/bin/psonn
# The NVIDIA container toolkit mounts only the driver parts these capabilities name: `graphics`
# brings the Vulkan ICD that wgpu needs (`compute` alone mounts CUDA, which psonn does not use).
ENV NVIDIA_VISIBLE_DEVICES=all NVIDIA_DRIVER_CAPABILITIES=compute,utility,graphics
# UID and GID 10001: the Kubernetes pods' securityContext (deploy/k8s) names the same ids.
RUN groupadd --gid 10001 psonn && useradd --create-home --uid 10001 --gid 10001 psonn
USER psonn
WORKDIR /home/psonn
ENTRYPOINT ["psonn"]
