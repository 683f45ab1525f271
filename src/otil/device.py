"""The torch device a command is asked to use, checked before anything is built on it."""

from __future__ import annotations

import torch


def check_device(device: str | torch.device) -> torch.device:
    """``device`` as a ``torch.device``; ``ValueError`` naming what to do if this torch cannot use it."""
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise ValueError(f"--device {device!r} is not a torch device (use cpu, cuda or cuda:N)") from exc
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            build = "a CPU-only build" if torch.version.cuda is None else f"CUDA {torch.version.cuda}, but no GPU is visible"
            raise ValueError(f"--device {device}: this torch ({torch.__version__}) is {build}; install a CUDA build "
                             "(README: installing torch) or use --device cpu")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise ValueError(f"--device {device}: only {torch.cuda.device_count()} GPU(s) visible")
    elif dev.type == "mps" and not torch.backends.mps.is_available():
        raise ValueError(f"--device {device}: MPS is not available here; use --device cpu")
    elif dev.type not in ("cpu", "cuda", "mps"):  # meta, xpu, ...: tensors there hold no data otil can train on
        raise ValueError(f"--device {device}: otil runs on cpu, cuda (or cuda:N) and mps, not {dev.type}")
    return dev


#: the encoder precisions the pixel backbones take (``precision`` of `otil.agents.DrQv2Config` / ``DQNConfig``)
PRECISIONS = ("auto", "float32", "bfloat16")


def bf16_is_native(device: str | torch.device = "cpu") -> bool:
    """True where bfloat16 convolutions run in hardware: a CPU with AVX512-BF16 or AMX (oneDNN's check), or a
    CUDA GPU that supports bfloat16. Elsewhere torch emulates them, slower than float32."""
    dev = torch.device(device)
    if dev.type == "cuda":
        return bool(torch.cuda.is_available() and torch.cuda.is_bf16_supported())
    if dev.type == "cpu":
        return bool(torch.backends.mkldnn.is_available() and torch.ops.mkldnn._is_mkldnn_bf16_supported())
    return False


def resolve_precision(precision: str, device: str | torch.device = "cpu") -> str:
    """``precision`` with ``auto`` replaced: bfloat16 where it is native (`bf16_is_native`), float32 elsewhere."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    if precision == "auto":
        return "bfloat16" if bf16_is_native(device) else "float32"
    return precision
