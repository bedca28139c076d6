#!/usr/bin/env bash
# The CUDA paths (AMP training, GPU inference, DDP over NCCL), on a machine with a GPU; about
# 3 minutes, under 8. Installs the full environment if it is not there. Prints one table.
set -euo pipefail
cd "$(dirname "$0")/.."
nvidia-smi -L || { echo "gpu_check: no NVIDIA GPU here" >&2; exit 2; }
test -x .venv/bin/python || make .venv/.installed
timeout 450 .venv/bin/python bench/gpu_check.py
