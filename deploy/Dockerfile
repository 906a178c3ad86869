# uwb-server image: `docker build -f deploy/Dockerfile -t uwb-server .` from the repository root.
# Two stages on Debian 12: the build stage compiles the three binaries as deploy/build.sh does
# (Debian's -dev packages, CMake Release); the runtime stage is bookworm-slim with only the
# shared libraries they load. Configuration is by UWB_* environment variables (README).
FROM debian:bookworm AS build
RUN apt-get update -qq \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
      cmake g++ make pkg-config libeigen3-dev \
      libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler \
      libsqlite3-dev libssl-dev libgtest-dev libgmock-dev libbenchmark-dev libmosquitto-dev \
      libcpp-httplib-dev libboost1.81-dev \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
# Only the three binaries: the tests run in CI on the host, not in the image build. One
# translation unit per folder of sources (unity): about half the compile time.
RUN cmake -S . -B /build -DCMAKE_BUILD_TYPE=Release -DCMAKE_UNITY_BUILD=ON >/dev/null \
 && cmake --build /build -j"$(nproc)" --target uwb-server uwbctl uwb-sim \
 && strip /build/server/uwb-server /build/client/uwbctl /build/client/uwb-sim

FROM debian:bookworm-slim
RUN apt-get update -qq \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
      libgrpc++1.51 libgrpc29 libprotobuf32 libabsl20220623 libre2-9 libc-ares2 \
      libsqlite3-0 libssl3 libmosquitto1 \
 && rm -rf /var/lib/apt/lists/* /var/cache/apt/* /var/log/apt /var/log/dpkg.log
# A fixed uid, so a host file (the token file, TLS key) can be given to it: chown 10001.
RUN groupadd --system --gid 10001 uwb \
 && useradd --system --uid 10001 --gid uwb --home-dir /data --no-create-home \
      --shell /usr/sbin/nologin uwb \
 && mkdir -p /data && chown uwb:uwb /data && chmod 700 /data
COPY --from=build /build/server/uwb-server /build/client/uwbctl /build/client/uwb-sim \
     /usr/local/bin/
COPY deploy/healthcheck.sh /usr/local/bin/uwb-healthcheck
# Inside a container the server must listen on every interface to be reachable through a
# published port. Without TLS that needs UWB_ALLOW_INSECURE_REMOTE=true, which the image
# deliberately does not set: give TLS files, or set it (compose.yaml does, saying why).
# The server's grace stays inside Docker's 10 s before SIGKILL (a normal stop takes well under
# a second; only a stuck call waits this long).
ENV UWB_LISTEN=0.0.0.0:50051 \
    UWB_DB=/data/uwb.db \
    UWB_SHUTDOWN_GRACE_S=5
VOLUME /data
EXPOSE 50051
USER uwb
WORKDIR /data
HEALTHCHECK --interval=10s --timeout=5s --start-period=10s --retries=3 \
  CMD ["/bin/sh", "/usr/local/bin/uwb-healthcheck"]
STOPSIGNAL SIGTERM
ENTRYPOINT ["/usr/local/bin/uwb-server"]
