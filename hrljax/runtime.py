"""Process-wide XLA settings, applied when `hrljax` is imported (before JAX starts its backend).

One setting, measured on 2 CPU cores with the pinned stack (`experiments/compile_times.py`,
`benchmarks/compile.json`): XLA's `while-loop-invariant-code-motion` pass is disabled. An MJX
env step closes over ~200 model and data arrays; that pass hoists work on them out of every
enclosing loop, which multiplies the loop-carried tuple (64 → 341 elements in PPO's update loop)
and the quadratic `WhileLoopSimplifier` that follows then dominated compilation: PPO on
PointMaze (256 envs × 32 steps, 4 epochs) compiled in 144 s, and TD3 in 24 s. Without the pass
they compile in 12 s and 10 s, and run as fast (the hoisted values were cheap to
recompute but costly to carry).

The flag is appended to `XLA_FLAGS` (merged with any `--xla_disable_hlo_passes` already
there).

`HRLJAX_FAST_COMPILE=1` (`tests/conftest.py` sets it for `make test`) also appends
`--xla_backend_optimization_level=0`: LLVM compiles the generated CPU code without its
optimisation passes. XLA's own HLO passes, and so the computation, are unchanged; the code runs
slower. Measured on 2 cores (`jit` of a 4-env wrapped step): PointMaze compiles in
13.7 s instead of 19.2 s and steps 2× slower; the orchard in 18.5 s instead of 30.0 s. A test
compiles far more than it runs; training and benchmarks keep the default.

Set `HRLJAX_XLA_DEFAULTS=0` to leave `XLA_FLAGS` untouched. Importing `hrljax`
after JAX has already started its backend cannot change the flags; `configure` then warns.

XLA compiles for the CPU it runs on, so the floats of a result depend on the machine too:
`host_cpu` names it, and every run and pipeline table records that name
(`hrljax.io.logging.code_fingerprint`). `make train ENV=orchard` from a clean clone on
an AVX-512 machine gives another table than on an earlier machine, and a third with
`XLA_FLAGS=--xla_cpu_max_isa=AVX2`: capping the vector ISA does not make two machines agree
(docs/performance.md).
"""

from __future__ import annotations

import functools
import os
import pathlib
import platform
import re
import warnings

DISABLED_PASSES = ("while-loop-invariant-code-motion",)
"""XLA HLO passes turned off (see the module docstring for why)."""

FAST_COMPILE_FLAG = "--xla_backend_optimization_level=0"
"""What `HRLJAX_FAST_COMPILE=1` adds to `XLA_FLAGS` (see the module docstring)."""

CPU_FEATURES = ("sse4_2", "avx", "avx2", "fma", "avx512f", "avx512dq", "avx512bw", "avx512vl",
                "avx512_vnni", "avx512_bf16", "avx512_fp16", "amx_tile", "amx_bf16", "amx_int8",
                "asimd", "sve", "sve2", "bf16", "i8mm")
"""The vector features (Linux `/proc/cpuinfo` names, x86 then ARM) that XLA's CPU code generation
can use; `describe_cpu` lists those a CPU has."""


def describe_cpu(cpuinfo: str) -> str:
    """One line naming the CPU that `cpuinfo` (the text of Linux's `/proc/cpuinfo`) describes:
    its first processor's model name, family and model numbers, and which of `CPU_FEATURES`
    it has, e.g. `"AMD EPYC (family 26, model 2): sse4_2 avx avx2 fma avx512f ..."`. Fields
    that are missing are left out (an ARM `cpuinfo` has `Features` and `CPU implementer`
    instead of `flags` and `model name`)."""
    first = cpuinfo.strip().split("\n\n")[0]
    fields = {}
    for line in first.splitlines():
        key, sep, value = line.partition(":")
        if sep:
            fields.setdefault(key.strip(), value.strip())
    name = (fields.get("model name") or fields.get("Model")
            or (f"CPU implementer {fields['CPU implementer']}" if "CPU implementer" in fields else "unknown CPU"))
    numbers = [f"{label} {fields[key]}" for key, label in (("cpu family", "family"), ("model", "model"))
               if fields.get(key, "").isdigit()]
    have = set((fields.get("flags") or fields.get("Features") or "").split())
    features = " ".join(f for f in CPU_FEATURES if f in have)
    if numbers:
        name += " (" + ", ".join(numbers) + ")"
    return f"{name}: {features or 'no listed vector features'}"


@functools.cache
def host_cpu() -> str:
    """`describe_cpu` of this machine (from `/proc/cpuinfo`; elsewhere Python's
    `platform.processor()` and `platform.machine()`). Computed once per process."""
    path = pathlib.Path("/proc/cpuinfo")
    if path.exists():
        return describe_cpu(path.read_text())
    return f"{platform.processor() or platform.machine() or 'unknown CPU'}: features not read"


def merged_flags(flags: str, disabled: tuple[str, ...] = DISABLED_PASSES) -> str:
    """`flags` (an `XLA_FLAGS` string) with `disabled` added to `--xla_disable_hlo_passes`."""
    match = re.search(r"--xla_disable_hlo_passes=(\S*)", flags)
    present = [p for p in match.group(1).split(",") if p] if match else []
    wanted = present + [p for p in disabled if p not in present]
    option = "--xla_disable_hlo_passes=" + ",".join(wanted)
    if match:
        return flags[:match.start()] + option + flags[match.end():]
    return f"{flags} {option}".strip()


def configure() -> None:
    """Applies the settings of this module to `os.environ["XLA_FLAGS"]` (idempotent), and picks
    MuJoCo's offscreen GL backend: `MUJOCO_GL=osmesa` (and `PYOPENGL_PLATFORM`) unless set or a
    display exists — MuJoCo reads it once, when it is first imported (`hrljax.video`)."""
    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("MUJOCO_GL", "osmesa")
        os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
    if os.environ.get("HRLJAX_XLA_DEFAULTS", "1") == "0":
        return
    flags = os.environ.get("XLA_FLAGS", "")
    new = merged_flags(flags)
    if os.environ.get("HRLJAX_FAST_COMPILE", "0") == "1" and "--xla_backend_optimization_level" not in new:
        new = f"{new} {FAST_COMPILE_FLAG}"
    if new == flags:
        return
    from jax._src import xla_bridge  # private, but the only way to know whether flags still apply

    if xla_bridge.backends_are_initialized():
        warnings.warn("hrljax was imported after JAX started its backend, so XLA_FLAGS cannot take "
                      f"--xla_disable_hlo_passes={','.join(DISABLED_PASSES)}; MJX programs will compile "
                      "several times slower. Import hrljax first.", stacklevel=3)
        return
    os.environ["XLA_FLAGS"] = new


def use_host_devices(count: int | None = None) -> int:
    """Asks XLA for `count` CPU devices (default: one per core) so that data-parallel work — an
    evaluation sweep's episodes, PPO's env batch — is split over the cores
    (`hrljax.envs.wrappers.VmapWrapper` shards over every device). It must run before JAX
    starts its backend; an `XLA_FLAGS` that already sets the count is left alone. Returns the
    count asked for (or already set); warns and returns the current device count if too late.

    Measured (`benchmarks/ssg/`): the full SSG grid of one HIRO agent on PointMaze takes 260 s
    cold with 2 host devices on 2 cores, against 1-device figures in `grid_time_1device.json`.
    Off-policy training is slower this way (`benchmarks/compile.json`: TD3 0.67×); keep it on one.
    """
    flags = os.environ.get("XLA_FLAGS", "")
    match = re.search(r"--xla_force_host_platform_device_count=(\d+)", flags)
    if match:
        return int(match.group(1))
    count = int(count or os.cpu_count() or 1)
    from jax._src import xla_bridge

    if xla_bridge.backends_are_initialized():
        import jax

        warnings.warn(f"use_host_devices({count}) came after JAX started its backend; it keeps "
                      f"{len(jax.devices())} device(s)", stacklevel=2)
        return len(jax.devices())
    os.environ["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={count}".strip()
    return count
