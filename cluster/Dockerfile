# The image of cluster/sweep-job.yaml: the sweep binary on the PATH and the
# repository's scenarios/ in the working directory. Build it from the
# repository root (the build context is the whole repository):
#
#   docker build -f cluster/Dockerfile -t registry.example/nmpc-sweep:latest .
#
# The workspace's .cargo/config.toml builds for the building machine's CPU;
# an image runs on other machines, so on x86-64 it is built for TARGET_CPU
# (x86-64-v3: AVX2 and FMA; x86-64-v2 for older nodes).
FROM rust:1.95-bookworm AS build
ARG TARGET_CPU=x86-64-v3
WORKDIR /src
COPY . .
RUN if [ "$(uname -m)" = x86_64 ]; then export RUSTFLAGS="-C target-cpu=$TARGET_CPU"; fi \
    && cargo build --release --locked --example sweep

FROM debian:bookworm-slim
WORKDIR /work
COPY --from=build /src/target/release/examples/sweep /usr/local/bin/sweep
COPY scenarios /work/scenarios
CMD ["sweep", "--help"]
