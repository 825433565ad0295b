"""casadi functions compiled to C (casadi code generation + the system C compiler), cached on disk.

:func:`compiled` turns an SX :class:`casadi.Function` into a ``casadi.external`` of the same signature whose
evaluation is native code instead of casadi's SX virtual machine. The shared libraries are kept in a cache
directory (:func:`cache_dir`: ``$LOCOMAN_CACHE_DIR`` or ``platformdirs.user_cache_dir("locoman")/compiled``)
under a key that hashes what the code depends on: the function's serialized form, the casadi version, the
compiler and its flags, the platform. A second process that needs the same function loads it without calling
the compiler. Entries are written atomically (compiled to a temporary name in the cache directory, then
``os.replace``), one ``filelock`` lock per key serializes concurrent writers, and a sha256 stored beside each
library is checked before loading: a corrupt or unloadable entry is deleted and rebuilt, never loaded.

Compile strategy, measured on the G1 walk's node functions (nw 91, ng 106; 2 cores shared with other work, so
timings carry ~30% noise; gcc 12.2, casadi 3.8.2). "VM" is casadi's SX virtual machine, same call, same run:

=============================================  ========  ======  ========  ==========================
node function, C variant                       SX instr  C size  gcc time  ms per call (VM)
=============================================  ========  ======  ========  ==========================
Hessian, one C function (locals), ``-O1``      1.38 M    36 MB   715 s     1.73 (7.9)
Hessian, one C function, ``-O0``               1.38 M    36 MB   55 s      14.0 (7.9): slower than VM
Hessian, ``cse=True``                          1.25 M    29 MB   --        VM 7.35 (7.9)
Hessian, work array, 2000-statement chunks     1.38 M    41 MB   241 s     1.87 (5.46)
Hessian, restrict work array, 100-st. chunks   1.38 M    43 MB   194 s     2.28 (6.70) (default)
Hessian, symmetric Jacobian, same (option)     1.05 M    33 MB   140 s     --
Jacobian (cse), one C function, ``-O1``        179 k     4.2 MB  21 s      0.209 (0.92)
Jacobian, work array, 2000-st. chunks          179 k     5.0 MB  24 s      0.335 (0.79)
Jacobian, same, ``-O0``                        179 k     5.0 MB  17 s      0.889 (0.78): slower than VM
Jacobian, 2000-st. chunks, locals per chunk    179 k     --      36 s      0.447 (0.95)
Jacobian, restrict work array, 2000-st. chunks 179 k     --      31 s      0.189 (0.75)
Jacobian, restrict, 500-st. chunks             179 k     --      21 s      0.201 (0.72)
Jacobian, restrict, 500, 19 -O1 passes off     179 k     --      32 s      0.351 (0.73)
Jacobian, restrict, 250-st. chunks             179 k     --      18 s      0.161 (0.75)
Jacobian, restrict, 100-st. chunks (default)   179 k     5.3 MB  19 s      0.144 (0.73)
Jacobian, restrict, 100-st. chunks, ``-Og``    179 k     --      16 s      0.579 (1.02)
=============================================  ========  ======  ========  ==========================

gcc's time grows superlinearly with the size of one C function (register allocation over one huge basic
block), so the functions are generated with their temporaries in casadi's work array (``avoid_stack``) and
their straight-line bodies cut into ``chunk``-statement ``noinline`` C functions whose work-array pointer is
``__restrict__`` (gcc then keeps temporaries in registers): the same operations in the same order, a compile
time linear in the size (~4 s per MB of C at ``-O1`` here). ``-O0`` code is slower than the VM, ``-Og`` code
only 1.8x faster.
The whole walk (52 nodes, 49 IPOPT iterations, ``benchmarks/solver_speed.py``): the five functions compile in
215 s (Hessian 194 s, Jacobian 18 s, the rest 3 s), a warm build loads them in about the time the SX build
takes; in IPOPT the Hessian evaluations took 3.6 s instead of 8.0 s and the Jacobian 0.36 s instead of 1.5 s.
The compiled Hessian is 16 MB of machine code, which no cache holds (2.28 ms per call is ~7 GB/s of code):
presumably that, not the flags, limits it (not measured); fewer operations
(``SeparableNLP(symmetric_hessian=True)``) is the lever left.
"""

from __future__ import annotations

import hashlib
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import casadi as cs

from locoman.io import atomic_write

CACHE_ENV = "LOCOMAN_CACHE_DIR"

#: Number of compiler runs and of libraries loaded from the cache in this process (tests read these).
counters = {"compiled": 0, "loaded": 0}


@dataclass(frozen=True)
class CompileOptions:
    """How node functions are compiled. ``flags``: C compiler flags; ``chunk``: statements per generated C
    function (0: casadi's code as generated, one C function with local temporaries); ``units``: translation units
    the chunks are spread over, compiled in parallel (default: one per core; see :func:`split_units`)."""

    compiler: str = "gcc"
    flags: tuple[str, ...] = ("-O1",)
    chunk: int = 100
    units: int = field(default_factory=lambda: os.cpu_count() or 1)


class BuildRecord(NamedTuple):
    """One compiler run: the function's ``name``, the C source's ``c_bytes`` and the compile time ``seconds``."""

    name: str
    c_bytes: int
    seconds: float


#: The compiler runs of this process, in order (benchmarks report them).
builds: list[BuildRecord] = []


class CacheEntry(NamedTuple):
    """One compiled library in the cache: its ``key``, ``path`` and ``size`` [bytes]."""

    key: str
    path: Path
    size: int


def cache_dir() -> Path:
    """The cache directory: ``$LOCOMAN_CACHE_DIR`` if set, else ``platformdirs.user_cache_dir("locoman")``'s
    ``compiled`` folder."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    import platformdirs

    return Path(platformdirs.user_cache_dir("locoman")) / "compiled"


def cache_key(f: cs.Function | str, options: CompileOptions) -> str:
    """sha256 (hex) of what the compiled code of ``f`` depends on: the function's serialized form, or a ``str``
    that determines it (see :class:`Deferred`)."""
    h = hashlib.sha256()
    settings = (str(options.chunk), str(options.units), sys.platform)
    for part in (cs.__version__, options.compiler, *options.flags, *settings):
        h.update(part.encode() + b"\0")
    h.update(platform.machine().encode() + b"\0")
    h.update((f if isinstance(f, str) else f.serialize()).encode())
    return h.hexdigest()


class Deferred(NamedTuple):
    """A function built only if the cache does not hold it: its ``name``, a ``source`` string that determines it
    (e.g. the serialized functions it is derived from and how) and ``make()``, which builds it. Saves building
    derivative expressions that a warm cache already holds compiled."""

    name: str
    source: str
    make: Callable[[], cs.Function]


def list_cache() -> list[CacheEntry]:
    """The compiled libraries in :func:`cache_dir`, sorted by key."""
    d = cache_dir()
    if not d.is_dir():
        return []
    return [CacheEntry(p.stem, p, p.stat().st_size) for p in sorted(d.glob("*.so"))]


def clear_cache() -> int:
    """Delete the cache's libraries and their checksums, each under its key's lock (the empty lock files and
    the temporary files of builds in progress stay); returns the number of libraries deleted."""
    import filelock

    entries = list_cache()
    for e in entries:
        with filelock.FileLock(str(e.path.with_suffix(".lock"))):
            e.path.unlink(missing_ok=True)
            e.path.with_suffix(".sha256").unlink(missing_ok=True)
    return len(entries)


_HEAD = re.compile(
    r"^static int (casadi_f\d+)\(const casadi_real\*\* arg, casadi_real\*\* res, casadi_int\* iw, "
    r"casadi_real\* w, int mem\) \{$"
)
_STMT = re.compile(r"^  (w\[\d+\]=.*;|if \(res\[\d+\]!=0\) res\[\d+\]\[\d+\]=.*;)$")


def split_bodies(source: str, chunk: int) -> str:
    """Cut each straight-line function body of casadi's generated C (temporaries in the work array ``w``) into
    ``noinline`` functions of ``chunk`` statements called in order: the same operations in the same order, so
    the same results to the bit. In them ``w`` is ``__restrict__`` (casadi's work vector never overlaps the
    input and output buffers), which lets gcc keep the temporaries in registers."""
    lines, out, i = source.split("\n"), [], 0
    while i < len(lines):
        m = _HEAD.match(lines[i])
        j = i + 1
        while m and j < len(lines) and _STMT.match(lines[j]):
            j += 1
        if not m or j >= len(lines) or lines[j] != "  return 0;":
            out.append(lines[i])
            i += 1
            continue
        name, body = m.group(1), lines[i + 1 : j]
        parts = [body[k : k + chunk] for k in range(0, len(body), chunk)]
        for n, part in enumerate(parts):
            out.append(
                f"static __attribute__((noinline)) void {name}_{n}("
                "const casadi_real** arg, casadi_real** res, casadi_real* __restrict__ w) {"
            )
            out += [*part, "}"]
        out.append(lines[i])
        out += [f"  {name}_{n}(arg, res, w);" for n in range(len(parts))]
        i = j
    return "\n".join(out)


_CHUNK = re.compile(r"^static __attribute__\(\(noinline\)\) void (casadi_f\d+_\d+)\((.*)\) \{$")


def _without_exports(lines: list[str]) -> list[str]:
    """``lines`` without the definitions of exported symbols (``CASADI_SYMBOL_EXPORT`` blocks)."""
    out, depth = [], 0
    for line in lines:
        if depth == 0 and not line.startswith("CASADI_SYMBOL_EXPORT"):
            out.append(line)
            continue
        depth += line.count("{") - line.count("}")
    return out


def split_units(source: str, units: int) -> list[str]:
    """Spread the chunk functions of :func:`split_bodies`' output over ``units`` C translation units, so that gcc
    compiles them in parallel: the first unit is the source with the chunks of the other units replaced by their
    declarations (hidden visibility); each other unit is the source's preamble (without its exported symbols; its
    internal symbols get a prefix of their own through casadi's ``CODEGEN_PREFIX``) and its share of the chunks.
    The chunks are ``noinline`` in either case, so the machine code of each is what one unit would hold. Returns
    ``[source]`` if there are fewer than two chunks per unit."""
    lines = source.split("\n")
    chunks = []  # (first line, last line, name, parameters)
    for i, line in enumerate(lines):
        m = _CHUNK.match(line)
        if m:
            chunks.append((i, lines.index("}", i), m.group(1), m.group(2)))
    if units < 2 or len(chunks) < 2 * units:
        return [source]
    preamble = _without_exports(lines[: chunks[0][0]])
    share = [chunks[u * len(chunks) // units : (u + 1) * len(chunks) // units] for u in range(units)]
    hidden, definition = '__attribute__((visibility("hidden")))', '__attribute__((noinline, visibility("hidden")))'
    moved = {i: (j, name, params) for part in share[1:] for i, j, name, params in part}
    main, i = [], 0
    while i < len(lines):
        if i in moved:
            j, name, params = moved[i]
            main.append(f"{hidden} void {name}({params});")
            i = j + 1
        else:
            main.append(lines[i])
            i += 1
    out = ["\n".join(main)]
    for u, part in enumerate(share[1:], start=1):
        text = [f"#define CASADI_CODEGEN_PREFIX\n#define CODEGEN_PREFIX unit{u}_", *preamble]
        for i, j, name, params in part:
            text += [f"{definition} void {name}({params}) {{", *lines[i + 1 : j + 1]]
        out.append("\n".join(text))
    return out


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _build(f: cs.Function, options: CompileOptions, so: Path) -> None:
    """Generate C for ``f``, compile it and move the library to ``so`` atomically, with its checksum beside."""
    with tempfile.TemporaryDirectory(dir=so.parent, prefix=".build-") as tmp:
        src = Path(tmp) / f"{f.name()}.c"
        cg = cs.CodeGenerator(src.name, {"with_header": False, "avoid_stack": options.chunk > 0})
        cg.add(f)
        cg.generate(tmp + os.sep)
        units = [src.read_text()]
        if options.chunk > 0:
            units = split_units(split_bodies(units[0], options.chunk), options.units)
        paths = [Path(tmp) / f"{f.name()}_{u}.c" for u in range(len(units))]
        for path, text in zip(paths, units, strict=True):
            path.write_text(text)

        def run(cmds: list[list[str]]) -> None:
            procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for cmd in cmds]
            for cmd, proc in zip(cmds, procs, strict=True):
                _, err = proc.communicate()
                if proc.returncode != 0:
                    raise RuntimeError(f"compiling {f.name()} failed ({' '.join(cmd)}):\n{err[-4000:]}")

        def compile_to(out: str) -> None:
            objs = [str(p.with_suffix(".o")) for p in paths]
            cc = [options.compiler, "-fPIC", *options.flags]
            run([[*cc, "-c", str(p), "-o", o] for p, o in zip(paths, objs, strict=True)])  # units in parallel
            run([[options.compiler, "-shared", *objs, "-o", out, "-lm"]])

        counters["compiled"] += 1
        t0 = time.perf_counter()
        atomic_write(so, compile_to)
        builds.append(BuildRecord(f.name(), sum(p.stat().st_size for p in paths), time.perf_counter() - t0))
    atomic_write(so.with_suffix(".sha256"), lambda out: Path(out).write_text(_sha256(so)))


def _load(name: str, so: Path, opts: dict) -> cs.Function | None:
    """Function ``name`` of the library at ``so`` as a casadi external (options ``opts``), or None if the
    library is missing, fails its checksum or its load."""
    sha = so.with_suffix(".sha256")
    if not (so.is_file() and sha.is_file()) or sha.read_text().strip() != _sha256(so):
        return None
    try:
        return cs.external(name, str(so), opts)
    except RuntimeError:
        return None


def compiled(
    f: cs.Function | Deferred, options: CompileOptions | None = None, external: dict | None = None
) -> cs.Function:
    """``f`` compiled to a shared library (from the cache if there, else built and cached) and loaded with
    ``casadi.external`` (its options ``external``): same inputs, outputs and sparsity, native evaluation. The
    external has no derivatives unless ``external`` enables some (e.g. ``{"enable_fd": True}``). A
    :class:`Deferred` ``f`` is keyed by its source and built only on a cache miss."""
    import filelock

    options = options or CompileOptions()
    if shutil.which(options.compiler) is None:
        raise RuntimeError(f"C compiler {options.compiler!r} not found: install it or use the SX engine")
    d = cache_dir()
    d.mkdir(parents=True, exist_ok=True)
    name = f.name if isinstance(f, Deferred) else f.name()
    key = cache_key(f.source if isinstance(f, Deferred) else f, options)
    so = d / f"{key}.so"
    with filelock.FileLock(str(d / f"{key}.lock")):
        ext = _load(name, so, external or {})
        if ext is not None:
            counters["loaded"] += 1
            return ext
        so.unlink(missing_ok=True)  # corrupt or half-written: rebuild, never load
        _build(f.make() if isinstance(f, Deferred) else f, options, so)
        ext = _load(name, so, external or {})
    if ext is None:
        raise RuntimeError(f"the library built for {name} at {so} does not load")
    return ext
