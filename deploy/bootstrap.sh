#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Installs the Debian 12 packages diverlink needs. Safe to run more than
# once: what is already installed is skipped.
#
#   deploy/bootstrap.sh           everything: build, tests, training, tools
#   deploy/bootstrap.sh build     what building and installing needs
#   deploy/bootstrap.sh runtime   only the shared libraries the installed
#                                 server and console load (a slim image)
#   deploy/bootstrap.sh list-runtime   prints that runtime list
#
# The container image (deploy/docker/Dockerfile) runs the build and runtime
# modes of this same script; tests/deploy/install_test.py checks that the
# runtime list covers what the installed binaries link.
set -euo pipefail

build=(
  build-essential cmake pkg-config git ca-certificates
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler
  libopencv-dev libopencv-contrib-dev libeigen3-dev libabsl-dev libssl-dev libcpp-httplib-dev
)
runtime=(
  ca-certificates libgrpc++1.51 libprotobuf32 libabsl20220623 libssl3
  libopencv-core406 libopencv-imgproc406 libopencv-imgcodecs406
  libopencv-videoio406 libopencv-dnn406 libopencv-contrib406 libcpp-httplib0.11
)
dev=(
  "${build[@]}"
  libgtest-dev libgmock-dev googletest libbenchmark-dev
  python3 python3-grpcio python3-grpc-tools python3-protobuf python3-yaml
  python3-numpy python3-opencv python3-torch python3-onnx
  libroscpp-dev libgeometry-msgs-dev ros-core python3-geometry-msgs
  clang-format tmux openssl clang libclang-rt-14-dev systemd
)

case "${1:-dev}" in
  dev) packages=("${dev[@]}") ;;
  build) packages=("${build[@]}") ;;
  runtime) packages=("${runtime[@]}") ;;
  list-runtime) printf '%s\n' "${runtime[@]}"; exit 0 ;;
  *) echo "usage: $0 [build|runtime|list-runtime]" >&2; exit 2 ;;
esac

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]} == 0)); then
  echo "bootstrap: all ${#packages[@]} packages already installed"
  exit 0
fi

sudo=""
if [[ $(id -u) -ne 0 ]]; then sudo="sudo"; fi
echo "bootstrap: installing ${missing[*]}"
$sudo apt-get update -q
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q --no-install-recommends "${missing[@]}"
