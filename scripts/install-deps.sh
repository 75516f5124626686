#!/usr/bin/env bash
# Installs every Debian 12 package topomap needs to build, test and run.
# This is the only place the package list lives: the README, .ci/run and
# docker/Dockerfile all call this script. Packages already present are skipped.
#
#   scripts/install-deps.sh            build + test + run packages
#   scripts/install-deps.sh --runtime  only what the runtime image needs
set -euo pipefail

build_packages=(
  build-essential cmake pkg-config git ca-certificates openssl
  clang-format
  clang libclang-rt-14-dev
  libopencv-dev libjpeg62-turbo-dev
  libeigen3-dev libabsl-dev
  libgrpc++-dev libprotobuf-dev protobuf-compiler protobuf-compiler-grpc
  libssl-dev
  libsqlite3-dev sqlite3 zlib1g-dev
  libpqxx-dev postgresql
  nginx
  libspdlog-dev libfmt-dev
  libcli11-dev nlohmann-json3-dev
  prometheus-cpp-dev libcpp-httplib-dev
  libgtest-dev libgmock-dev
  libbenchmark-dev
  libboost-graph-dev
  libceres-dev
  libhnswlib-dev libfaiss-dev
  opencv-doc
  python3 python3-grpcio python3-protobuf python3-numpy python3-opencv
  python3-pip python3-setuptools python3-wheel
  python3-matplotlib
  docker-compose
  chromium
)

runtime_packages=(
  ca-certificates
  libopencv-core406 libopencv-imgproc406 libopencv-imgcodecs406
  libopencv-features2d406 libopencv-calib3d406 libopencv-videoio406
  libopencv-video406
  libgrpc++1.51 libprotobuf32 libabsl20220623 libsqlite3-0 libspdlog1.10 libfmt9
  libpqxx-6.4 libpq5
  libssl3 libprometheus-cpp-core1.0 libprometheus-cpp-pull1.0
  libcpp-httplib0.11
  libceres3 libjpeg62-turbo
  nginx
)

if [[ "${1:-}" == "--runtime" ]]; then
  wanted=("${runtime_packages[@]}")
else
  wanted=("${build_packages[@]}")
fi

missing=()
for pkg in "${wanted[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "ok installed"; then
    missing+=("$pkg")
  fi
done

if [[ ${#missing[@]} -eq 0 ]]; then
  echo "install-deps: all ${#wanted[@]} packages present"
  exit 0
fi

echo "install-deps: installing ${missing[*]}"
sudo=""
if [[ $(id -u) -ne 0 ]]; then sudo="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get update -qq
$sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
