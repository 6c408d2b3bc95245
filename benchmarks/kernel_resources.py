"""Registers and per-thread stack of the renderer's CUDA kernels, without a GPU.

    python benchmarks/kernel_resources.py --out kernels.json
    python benchmarks/kernel_resources.py --package .ab/old --ptxas /path/to/ptxas

Warp compiles each kernel module ahead of time for an architecture (``--arch``, default 90: H100
and H200) with the NVRTC inside its wheel, which needs no driver. From the cubin: registers per
thread and the stack frame [bytes per thread] in local memory; from the PTX: the local depot
[bytes], what the front end itself put in local memory (the BVH traversal stacks), so the frame
over the depot is what the register allocator spilled. With ``--ptxas`` (a CUDA 13 ptxas, as the
``nvidia-cuda-nvcc`` wheel ships; Warp 1.19's NVRTC writes PTX 9.4), also the spill stores and
loads ptxas reports for the same PTX. A kernel at 255 registers runs at most 256 threads per SM of
an H100, and its spills move through L1 and L2: static figures, to read beside the timings of
``render.py`` and ``gpu/render_ab.sh`` on a card. ``--package DIR`` measures the rfworld package in
DIR (another version, as ``gpu/render_ab.sh`` takes); ``--trace-options`` compiles ``trace_paths``
with launch bounds, with or without Warp's grid-stride loop or with shared-memory spills, as the
tails of ``gpu/render_ab.sh``'s variants do (:func:`trace_options`).
"""

from __future__ import annotations

import argparse
import importlib
import json
import platform
import re
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

MODULES = (
    "rfworld.rf_render.kernels.geometry",
    "rfworld.rf_render.kernels.paths",
    "rfworld.rf_render.kernels.synthesis",
    "rfworld.rf_render.kernels.reuse",
    "rfworld.rf_render.imaging",
)
_EIATTR_FRAME_SIZE = 0x11
_EIATTR_REGCOUNT = 0x2F
_EIFMT_SVAL = 4


def _kernel_name(symbol: str) -> str:
    """``trace_paths_9804db26_cuda_kernel_forward`` -> ``trace_paths``."""
    return re.sub(r"_[0-9a-f]{8}_cuda_kernel_(forward|backward)$", "", symbol)


def cubin_resources(path: Path) -> dict[str, dict]:
    """Per forward kernel of a cubin (ELF): registers, stack frame [bytes] and code [bytes], from
    the EIATTR_REGCOUNT and EIATTR_FRAME_SIZE entries of its ``.nv.info`` section."""
    b = path.read_bytes()
    if b[:4] != b"\x7fELF" or b[4] != 2:
        raise ValueError(f"{path} is not a 64-bit ELF cubin")
    (shoff,) = struct.unpack_from("<Q", b, 0x28)
    shentsize, shnum, shstrndx = struct.unpack_from("<HHH", b, 0x3A)
    sections = []
    for i in range(shnum):
        name, kind, _, _, off, size, link, _, _, _ = struct.unpack_from(
            "<IIQQQQIIQQ", b, shoff + i * shentsize
        )
        sections.append({"name": name, "type": kind, "off": off, "size": size, "link": link})

    def text(off: int) -> str:
        return b[off : b.index(0, off)].decode()

    for s in sections:
        s["name"] = text(sections[shstrndx]["off"] + s["name"])
    symtab = next(s for s in sections if s["type"] == 2)  # SHT_SYMTAB
    names = [
        text(
            sections[symtab["link"]]["off"] + struct.unpack_from("<I", b, symtab["off"] + 24 * i)[0]
        )
        for i in range(symtab["size"] // 24)
    ]
    attrs: dict[str, dict] = {}
    for s in sections:
        if s["name"] != ".nv.info":
            continue
        data, i = b[s["off"] : s["off"] + s["size"]], 0
        while i + 4 <= len(data):
            fmt, attr, value = struct.unpack_from("<BBH", data, i)
            i += 4
            if fmt != _EIFMT_SVAL:
                continue
            payload, i = data[i : i + value], i + value
            if attr in (_EIATTR_REGCOUNT, _EIATTR_FRAME_SIZE) and len(payload) == 8:
                symbol, v = struct.unpack("<II", payload)
                key = "registers" if attr == _EIATTR_REGCOUNT else "stack_bytes"
                attrs.setdefault(names[symbol], {})[key] = v
    code = {
        s["name"][len(".text.") :]: s["size"] for s in sections if s["name"].startswith(".text.")
    }
    return {
        _kernel_name(sym): {**a, "code_bytes": code[sym]}
        for sym, a in attrs.items()
        if sym in code and sym.endswith("_forward")
    }


def ptx_local_depots(ptx: str) -> dict[str, int]:
    """[bytes] of each forward entry's ``__local_depot`` in PTX text (0 where it has none)."""
    out = {}
    for m in re.finditer(r"\.entry (\w+_cuda_kernel_forward)\((.*?)\n\}", ptx, re.S):
        depot = re.search(r"\.local \.align \d+ \.b8\s+__local_depot\d+\[(\d+)\]", m.group(2))
        out[_kernel_name(m.group(1))] = int(depot.group(1)) if depot else 0
    return out


def ptxas_spills(ptxas: str, ptx_path: Path, arch: int) -> dict[str, dict]:
    """Spill stores and loads [bytes] per forward kernel from ``ptxas -v``."""
    run = subprocess.run(
        [ptxas, "-v", f"-arch=sm_{arch}", str(ptx_path), "-o", str(ptx_path.with_suffix(".o"))],
        capture_output=True,
        text=True,
        check=True,
    )
    out, kernel = {}, None
    for line in run.stderr.splitlines():
        m = re.search(r"Function properties for (\w+)", line)
        if m:
            kernel = m.group(1)
            continue
        m = re.search(r"(\d+) bytes spill stores, (\d+) bytes spill loads", line)
        if m and kernel and kernel.endswith("_cuda_kernel_forward"):
            out[_kernel_name(kernel)] = {
                "spill_store_bytes": int(m.group(1)),
                "spill_load_bytes": int(m.group(2)),
            }
    return out


def _compile(module, arch: int, out_dir: Path, use_ptx: bool) -> Path:
    import warp as wp

    (path,) = wp.compile_aot_module(module, arch=arch, module_dir=out_dir, use_ptx=use_ptx)
    return Path(path)


def measure(module_name: str, arch: int = 90, ptxas: str | None = None) -> dict[str, dict]:
    """Per kernel of ``module_name``: registers, stack [bytes], local depot [bytes], spilled
    [bytes] (stack over depot), code [bytes], and with ``ptxas`` its spill stores and loads."""
    import warp as wp

    wp.init()
    module = importlib.import_module(module_name)
    with tempfile.TemporaryDirectory() as tmp:
        cubin = cubin_resources(_compile(module, arch, Path(tmp) / "cubin", use_ptx=False))
        ptx_path = _compile(module, arch, Path(tmp) / "ptx", use_ptx=True)
        ptx = ptx_path.read_bytes().rstrip(b"\0").decode()
        depots = ptx_local_depots(ptx)
        spills = {}
        if ptxas:
            clean = ptx_path.with_name("clean.ptx")
            clean.write_text(ptx)
            spills = ptxas_spills(ptxas, clean, arch)
    return {
        name: {
            **r,
            "local_depot_bytes": depots.get(name, 0),
            "spilled_bytes": r["stack_bytes"] - depots.get(name, 0),
            **spills.get(name, {}),
        }
        for name, r in sorted(cubin.items())
    }


def trace_options(spec: str) -> tuple[dict, int | None]:
    """``trace_paths``' own CUDA options, and the threads per block to launch its module in (None:
    Warp's 256), from ``spec``'s words: "nogs" (no grid-stride loop: one thread per item, the
    default), "gs" (Warp's grid-stride loop, the default before), "smem"
    (ptxas may spill registers to shared memory), "lbT/B" (launch bounds: T threads per block, at
    least B blocks per SM, so at most 65536 / (T B) registers a thread)."""
    options, block = {}, None
    for word in spec.split():
        if word in ("nogs", "gs"):
            options["grid_stride"] = word == "gs"
        elif word == "smem":
            options["enable_cuda_smem_spilling"] = True
        elif m := re.fullmatch(r"lb(\d+)/(\d+)", word):
            block = int(m.group(1))
            if not (32 <= block <= 1024 and block % 32 == 0) or int(m.group(2)) < 1:
                raise ValueError(f"launch bounds {word!r}: T a multiple of 32 up to 1024, B >= 1")
            options["launch_bounds"] = (block, int(m.group(2)))
        else:
            raise ValueError(f"trace option {word!r}: one of nogs, gs, smem, lbT/B (e.g. lb256/2)")
    return options, block


def _tracing_module():
    """The module holding ``trace_paths`` (an older package's: its one tracer module)."""
    try:
        from rfworld.rf_render.kernels import paths
    except ImportError:
        from rfworld.rf_render import tracer as paths
    return paths


def apply_trace_options(spec: str) -> None:
    """Sets :func:`trace_options` ``spec`` on the imported ``trace_paths``, before its module is
    loaded (kernel options are part of the module's hash, so a changed kernel compiles afresh)."""
    import warp as wp

    paths = _tracing_module()
    options, block = trace_options(spec)
    paths.trace_paths.options.update(options)
    if block is not None:
        wp.set_module_options({"block_dim": block}, module=paths)
        launch_in_blocks(block, kernels=(paths.trace_paths,))


def launch_in_blocks(block: int, kernels=None) -> None:
    """Makes every later ``wp.launch`` of ``kernels`` (default: every kernel of the tracing module)
    run in blocks of ``block`` threads, also where the caller names its own block size (the
    renderer launches ``trace_paths`` in blocks of ``kernels.paths.TRACE_BLOCK``). ``wp.launch`` takes 256
    whatever the module's ``block_dim`` option, and a kernel compiled with launch bounds of T
    threads fails to launch in blocks of more than T."""
    import warp as wp

    paths = _tracing_module()
    inner = wp.launch

    def launch(kernel, *args, **kwargs):
        if kernels is None:
            chosen = kernel.module.name == paths.__name__
        else:
            chosen = any(kernel is k for k in kernels)
        if chosen:
            kwargs["block_dim"] = block
        return inner(kernel, *args, **kwargs)

    wp.launch = launch


def run(package: str | None, arch: int, ptxas: str | None, options: str = "") -> dict:
    if package:
        sys.path.insert(0, str(Path(package).resolve()))
    import warp as wp

    import rfworld

    apply_trace_options(options)

    result = {
        "machine": platform.node(),
        "warp": wp.config.version,
        "arch": arch,
        "package": str(Path(rfworld.__file__).parent),
        "trace_options": options,
        "modules": {m: measure(m, arch, ptxas) for m in MODULES},
    }
    for m, kernels in result["modules"].items():
        for name, r in kernels.items():
            print(m, name, json.dumps(r))
    return result


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--arch", type=int, default=90, help="SM architecture (90: H100, H200)")
    p.add_argument(
        "--package", default=None, help="directory holding the rfworld package to measure"
    )
    p.add_argument("--ptxas", default=None, help="a CUDA 13 ptxas, for spill stores and loads")
    p.add_argument(
        "--trace-options",
        default="",
        help='trace_paths compiled with these CUDA options: "nogs", "gs", "smem", "lbT/B" (e.g. "lb256/2")',
    )
    p.add_argument("--out", default=None, help="JSON file to write")
    a = p.parse_args()
    if a.package and not (Path(a.package) / "rfworld").is_dir():
        p.error(f"--package {a.package} holds no rfworld package")
    try:
        trace_options(a.trace_options)
    except ValueError as e:
        p.error(str(e))
    result = run(a.package, a.arch, a.ptxas, a.trace_options)
    if a.out:
        from rfworld.datasets.atomic import atomic_write_json

        atomic_write_json(a.out, result)


if __name__ == "__main__":
    main()
