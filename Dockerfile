# ehc for campaigns on a cluster (Kubernetes Indexed Jobs, or any container runtime):
# the release binary, the ONNX Runtime library, the configurations and the detector model.
#   docker build -t ehc:latest .
#   docker run --rm -v "$PWD/out:/out" ehc:latest campaign --runs 8 --out /out/campaign
# Build stage: Debian 12 with the toolchain; scripts/setup.sh installs the Debian packages of
# scripts/apt-packages.txt and fetches the pinned ONNX Runtime into vendor/.
FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY . .
RUN scripts/setup.sh && cargo build --release --locked --bin ehc

# Run stage: the OpenCV runtime libraries only (the -dev package pulls them all in on Debian;
# listing the ~20 runtime sonames by hand breaks with every OpenCV point release).
FROM debian:bookworm-slim
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends libopencv-dev \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /opt/ehc
COPY --from=build /src/target/release/ehc /usr/local/bin/ehc
COPY --from=build /src/vendor/onnxruntime/ vendor/onnxruntime/
COPY configs/ configs/
COPY assets/ assets/
# ehc finds configs/ and assets/ relative to its working directory (/opt/ehc).
RUN useradd --system --uid 10001 ehc && mkdir /out && chown ehc /out
USER ehc
ENTRYPOINT ["/usr/local/bin/ehc"]
CMD ["--help"]
