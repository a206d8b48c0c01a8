# deltamapd on Debian 12, multi-stage: build with the -dev packages (no test
# packages: the image builds without the tests), run with only the runtime
# libraries, as a non-root user, with a health check. Build from the
# repository root (.dockerignore keeps host build trees and data out):
#   docker build -f deploy/Dockerfile -t deltamapd .
FROM debian:12 AS build
RUN apt-get update && apt-get install -y --no-install-recommends \
      cmake g++ make pkg-config libflann-dev liblz4-dev libeigen3-dev libboost-dev librocksdb-dev \
      nlohmann-json3-dev prometheus-cpp-dev libcairo2-dev zlib1g-dev libstb-dev libcli11-dev && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
RUN cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DDELTAMAP_BUILD_TESTS=OFF -DDELTAMAP_BUILD_BENCHMARKS=OFF \
 && cmake --build build -j"$(nproc)" --target deltamapd deltamap \
 && mkdir -p /out/lib && cp build/server/deltamapd build/clients/deltamap /out/ \
 && cp build/index/libdeltamap_gemm_*.so /out/lib/

FROM debian:12
RUN apt-get update && apt-get install -y --no-install-recommends \
      librocksdb7.8 libprometheus-cpp-core1.0 liblz4-1 zlib1g libgomp1 libcairo2 libstb0 curl && rm -rf /var/lib/apt/lists/* \
 && useradd --system --home /var/lib/deltamap deltamap && mkdir -p /var/lib/deltamap && chown deltamap /var/lib/deltamap
COPY --from=build /out/deltamapd /out/deltamap /usr/local/bin/
COPY --from=build /out/lib/ /usr/local/lib/
RUN ldconfig
USER deltamap
ENV DELTAMAP_DATA_DIR=/var/lib/deltamap DELTAMAP_LISTEN=0.0.0.0:8080
EXPOSE 8080
VOLUME /var/lib/deltamap
# /livez: the process serves (readiness, /readyz, also waits for the maps).
HEALTHCHECK --interval=10s --timeout=3s --start-period=30s --retries=3 \
  CMD curl -fsS http://127.0.0.1:8080/livez >/dev/null || exit 1
ENTRYPOINT ["/usr/local/bin/deltamapd"]
