# topomap: topomapd (the gRPC server) and topomap (the operator console).
#
#   docker build -f docker/Dockerfile -t topomap .      (from the repo root)
#
# The build stage installs with the project's own script and runs the same
# cmake configuration as scripts/test.sh, minus tests and benchmarks and
# with portable code (the image may run on another CPU than it was built on).
# Each stage copies install-deps.sh alone before anything else, so the
# package layers stay cached while the sources change (.dockerignore keeps
# build folders, databases and .git out of the context).

FROM debian:12 AS build
ENV DEBIAN_FRONTEND=noninteractive
COPY scripts/install-deps.sh /src/scripts/install-deps.sh
RUN /src/scripts/install-deps.sh && rm -rf /var/lib/apt/lists/*
COPY . /src
WORKDIR /src
RUN cmake -S /src -B /build -DCMAKE_BUILD_TYPE=RelWithDebInfo \
      -DTOPOMAP_NATIVE_ARCH=OFF -DTOPOMAP_BUILD_TESTS=OFF \
      -DTOPOMAP_BUILD_BENCHMARKS=OFF \
 && cmake --build /build -j "$(nproc)" --target topomapd topomap \
 && cmake --install /build --prefix /install --strip

FROM debian:12 AS runtime
ENV DEBIAN_FRONTEND=noninteractive
COPY scripts/install-deps.sh /tmp/install-deps.sh
RUN /tmp/install-deps.sh --runtime && rm -rf /var/lib/apt/lists/* /tmp/install-deps.sh
COPY --from=build /install/bin/topomapd /install/bin/topomap /usr/local/bin/
COPY docker/topomapd-entrypoint.sh /usr/local/bin/topomapd-entrypoint
COPY docker/topomap-console.sh /usr/local/bin/topomap-console
# The compose profile `cluster`'s front door (Debian's nginx, a runtime
# package) runs from this image too.
COPY docker/nginx-entrypoint.sh /usr/local/bin/nginx-entrypoint
COPY docker/nginx-cluster.conf.in /etc/topomap/nginx-cluster.conf.in
RUN useradd --system --uid 10001 --home-dir /var/lib/topomap --create-home topomap \
 && chmod 0755 /usr/local/bin/topomapd-entrypoint /usr/local/bin/topomap-console \
      /usr/local/bin/nginx-entrypoint
USER topomap
WORKDIR /var/lib/topomap
# 4096 x 4096, the server's default image limit.
ENV OPENCV_IO_MAX_IMAGE_PIXELS=16777216 \
    TOPOMAP_SERVER=127.0.0.1:50051
EXPOSE 50051
VOLUME ["/var/lib/topomap"]
HEALTHCHECK --interval=15s --timeout=5s --start-period=20s \
  CMD ["topomap-console", "health"]
ENTRYPOINT ["topomapd-entrypoint"]
