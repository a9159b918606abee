"""Mutation fuzzing of ergocap's readers: deterministic cases, isolated workers, outcome classes.

A *case* is ``(target, case number)`` under a master seed: the seed file(s) of the
target and the mutations applied are drawn from ``random.Random`` seeded with those,
so any case is rebuilt exactly from its number (``python -m tests.fuzz.engine TARGET
CASE`` writes it out). Cases run in worker subprocesses (``python -m tests.fuzz.worker``)
under a memory limit; the parent watches each case's wall time, so that

- ``clean``: the reader raised an :class:`~ergocap.errors.ErgocapError` naming the file;
- ``unnamed``: an ErgocapError whose message does not name the file;
- ``accepted``: it returned a result that passes the target's plausibility checks;
- ``violation``: it returned a result that does not (garbage accepted);
- ``unexpected``: any other exception (the type is recorded);
- ``hang``: the case ran past the time limit (the worker is killed);
- ``crash``: the worker died (a signal such as SIGSEGV, or the memory limit).

The last four (and ``unnamed``) are defects; the suite's floor is zero of each.
"""

from __future__ import annotations

import json
import os
import random
import re
import select
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

REPO = Path(__file__).resolve().parents[2]
DEFECTS = ("unnamed", "violation", "unexpected", "hang", "crash")
#: ``harness``: the case could not be built (a bug of the fuzzer, not of the reader).
OUTCOMES = ("clean", "accepted", "harness") + DEFECTS

#: Mutated inputs are capped at this size (a depth bomb or a repeated line stays small).
MAX_CASE_BYTES = 2_000_000

_INTERESTING_BYTES = (0x00, 0x01, 0x7F, 0x80, 0xFF, 0x20, 0x0A, 0x22, 0x5B, 0x7B)
_INTERESTING_INTS = (0, 1, 2, 0x7F, 0x80, 0xFF, 0x100, 0x7FFF, 0x8000, 0xFFFF, 0x10000, 0x7FFFFFFF, 0x80000000,
                     0xFFFFFFFF, 0xFFFFFFFE)
_INTERESTING_NUMBERS = ("0", "-0", "1", "-1", "2", "nan", "NaN", "inf", "-inf", "1e300", "-1e300", "1e-300", "1e12",
                        "4294967295", "4294967296", "65535", "65536", "2147483648", "-2147483649", "20000000",
                        "999999999999", "99999999999999999999999999", "1e400", "0x10", "1_000", "", " ", "1e",
                        ".", "-", "9" * 5000, "0.5", "3e35", "1e-7", "123456789.123456789")
_TOML_VALUES = ("[]", "{}", '""', '"x"', "true", "false", "0", "-1", "nan", "inf", "1e308", "[1, 2]", "[[1]]",
                '{a = 1}', '"\\u0000"', "1979-05-27T07:32:00Z", "[" * 2000 + "]" * 2000, "{a=" * 800 + "1" + "}" * 800)
_JSON_VALUES = ([], {}, "", "x", True, False, None, 0, -1, 1e308, 1.5, [1, 2], [[1]], {"a": 1}, [None] * 4,
                [0.0, 0.0, 0.0, 0.0], [1e300, 0, 0, 0], "nan")


# -- mutators: (rng, data) -> data ------------------------------------------------------
def _bitflip(rng: random.Random, d: bytes) -> bytes:
    if not d:
        return d
    b = bytearray(d)
    for _ in range(rng.choice((1, 1, 2, 4, 8, 16))):
        i = rng.randrange(len(b))
        b[i] ^= 1 << rng.randrange(8)
    return bytes(b)


def _byte_set(rng: random.Random, d: bytes) -> bytes:
    if not d:
        return d
    b = bytearray(d)
    for _ in range(rng.randint(1, 8)):
        b[rng.randrange(len(b))] = rng.choice(_INTERESTING_BYTES) if rng.random() < 0.7 else rng.randrange(256)
    return bytes(b)


def _int_set(rng: random.Random, d: bytes) -> bytes:
    if len(d) < 4:
        return d
    b = bytearray(d)
    width = rng.choice((2, 4))
    v = rng.choice(_INTERESTING_INTS) if rng.random() < 0.8 else rng.getrandbits(8 * width)
    v &= (1 << (8 * width)) - 1
    # Binary formats keep their counts near the start: bias the offset there.
    i = rng.randrange(min(len(b) - width + 1, 1024)) if rng.random() < 0.6 else rng.randrange(len(b) - width + 1)
    b[i:i + width] = v.to_bytes(width, rng.choice(("little", "big")))
    return bytes(b)


def _truncate(rng: random.Random, d: bytes) -> bytes:
    if not d:
        return d
    r = rng.random()
    k = rng.randrange(min(len(d), 64)) if r < 0.2 else (len(d) - rng.randrange(1, min(len(d), 200) + 1)
                                                          if r < 0.5 else rng.randrange(len(d)))
    return d[:max(k, 0)]


def _delete_chunk(rng: random.Random, d: bytes) -> bytes:
    if len(d) < 2:
        return d
    i = rng.randrange(len(d))
    n = rng.choice((1, 2, 4, 16, 64, 512, 4096))
    return d[:i] + d[i + n:]


def _duplicate_chunk(rng: random.Random, d: bytes) -> bytes:
    if len(d) < 2:
        return d
    i = rng.randrange(len(d))
    n = min(rng.choice((1, 4, 16, 64, 512, 4096)), len(d) - i)
    j = rng.randrange(len(d) + 1)
    return d[:j] + d[i:i + n] * rng.choice((1, 1, 2, 10)) + d[j:]


def _insert_random(rng: random.Random, d: bytes) -> bytes:
    j = rng.randrange(len(d) + 1)
    return d[:j] + bytes(rng.randrange(256) for _ in range(rng.choice((1, 2, 8, 64)))) + d[j:]


def _append_garbage(rng: random.Random, d: bytes) -> bytes:
    return d + rng.choice((b"\x00", b"\xff" * 16, b"\n\n", b",,,,", b"\r", os.urandom(0) + bytes(range(256))))


def _text(d: bytes) -> str | None:
    try:
        return d.decode("utf-8")
    except UnicodeDecodeError:
        return None


_NUM = re.compile(r"-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?")


def _number_replace(rng: random.Random, d: bytes) -> bytes:
    t = _text(d)
    if t is None:
        return _bitflip(rng, d)
    spans = [m.span() for m in _NUM.finditer(t)]
    if not spans:
        return d
    for _ in range(rng.choice((1, 1, 2, 3))):
        a, b = spans[rng.randrange(len(spans))]
        t = t[:a] + rng.choice(_INTERESTING_NUMBERS) + t[b:]
        spans = [m.span() for m in _NUM.finditer(t)] or [(0, 0)]
    return t.encode()


def _lines(rng: random.Random, d: bytes) -> bytes:
    t = _text(d)
    if t is None:
        return _delete_chunk(rng, d)
    ls = t.split("\n")
    if len(ls) < 2:
        return d
    i, j = rng.randrange(len(ls)), rng.randrange(len(ls))
    op = rng.randrange(5)
    if op == 0:
        ls.insert(j, ls[i])
    elif op == 1:
        del ls[i]
    elif op == 2:
        ls[i], ls[j] = ls[j], ls[i]
    elif op == 3:
        ls[i:i] = [ls[i]] * rng.choice((10, 100, 1000))
    else:
        ls[i] = ls[i][: rng.randrange(len(ls[i]) + 1)]
    return "\n".join(ls).encode()


def _separators(rng: random.Random, d: bytes) -> bytes:
    t = _text(d)
    if t is None:
        return d
    seps = [m.start() for m in re.finditer(r"[,\t;= ]", t)]
    if not seps:
        return d
    for _ in range(rng.choice((1, 2, 8))):
        i = seps[rng.randrange(len(seps))]
        t = t[:i] + rng.choice((",", "\t", ";", "", ",,", "\n", "=", ":")) + t[i + 1:]
    return t.encode()


def _nest(rng: random.Random, d: bytes) -> bytes:
    depth = rng.choice((64, 200, 1000, 5000, 50_000, 200_000))
    o, c = rng.choice(((b"[", b"]"), (b"{", b"}"), (b'{"a":', b"}"), (b"<a>", b"</a>"), (b"[", b"")))
    j = rng.randrange(len(d) + 1)
    if rng.random() < 0.5:  # a value position: after a '=' or ':' if there is one
        for sep in (b"= ", b"=", b": ", b":"):
            k = d.find(sep, rng.randrange(len(d) + 1) if d else 0)
            if k >= 0:
                j = k + len(sep)
                break
    return d[:j] + o * depth + (b"1" if c else b"") + c * depth + d[j:]


def _bad_utf8(rng: random.Random, d: bytes) -> bytes:
    j = rng.randrange(len(d) + 1)
    bad = rng.choice((b"\xff\xfe", b"\xc3", b"\xe2\x82", b"\xed\xa0\x80", b"\x80", b"\x00", b"\xef\xbb\xbf"))
    if rng.random() < 0.1:
        return d.decode("latin-1").encode("utf-16")
    return d[:j] + bad + d[j:]


def _toml_value(rng: random.Random, d: bytes) -> bytes:
    t = _text(d)
    if t is None:
        return d
    eqs = [m.end() for m in re.finditer(r"^\s*[\w.\"-]+\s*=\s*", t, re.M)]
    if not eqs:
        return _nest(rng, d)
    j = eqs[rng.randrange(len(eqs))]
    end = t.find("\n", j)
    end = len(t) if end < 0 else end
    return (t[:j] + rng.choice(_TOML_VALUES) + t[end:]).encode()


def _json_tree(rng: random.Random, d: bytes) -> bytes:
    t = _text(d)
    try:
        doc = json.loads(t) if t is not None else None
    except (ValueError, RecursionError):  # already a depth bomb, or not JSON any more
        doc = None
    if doc is None:
        return _nest(rng, d)
    paths: list[tuple] = []

    def walk(x, p, depth=0):
        paths.append(p)
        if depth > 12:
            return
        if isinstance(x, dict):
            for k, v in x.items():
                walk(v, p + (k,), depth + 1)
        elif isinstance(x, list):
            for i, v in enumerate(x[:8]):
                walk(v, p + (i,), depth + 1)

    walk(doc, ())
    p = paths[rng.randrange(len(paths))]
    op = rng.randrange(4)
    if op == 0 or not p:
        new = rng.choice(_JSON_VALUES)
    elif op == 1:
        new = "__DEEP__"
    else:
        new = None
    if not p:
        doc = new if op != 1 else "__DEEP__"
    else:
        parent = doc
        for k in p[:-1]:
            parent = parent[k]
        k = p[-1]
        if op == 2 and isinstance(parent, dict):
            del parent[k]
        elif op == 3 and isinstance(parent, dict):
            parent[rng.choice(("extra", "__proto__", "", "x" * 300))] = rng.choice(_JSON_VALUES)
        else:
            parent[k] = new if op != 2 else rng.choice(_JSON_VALUES)
    try:
        s = json.dumps(doc)
    except (ValueError, RecursionError, TypeError):
        return d
    if '"__DEEP__"' in s:
        depth = rng.choice((50, 500, 5000, 100_000))
        s = s.replace('"__DEEP__"', "[" * depth + "]" * depth, 1)
    return s.encode()


MUTATORS: dict[str, Callable[[random.Random, bytes], bytes]] = {
    "bitflip": _bitflip, "byte_set": _byte_set, "int_set": _int_set, "truncate": _truncate,
    "delete_chunk": _delete_chunk, "duplicate_chunk": _duplicate_chunk, "insert_random": _insert_random,
    "append_garbage": _append_garbage, "number_replace": _number_replace, "lines": _lines,
    "separators": _separators, "nest": _nest, "bad_utf8": _bad_utf8, "toml_value": _toml_value,
    "json_tree": _json_tree,
}
#: Mutator weights per kind of seed file.
WEIGHTS = {
    "text": {"bitflip": 2, "byte_set": 1, "truncate": 2, "delete_chunk": 1, "duplicate_chunk": 1, "insert_random": 1,
             "append_garbage": 1, "number_replace": 6, "lines": 3, "separators": 2, "nest": 1, "bad_utf8": 1},
    "toml": {"bitflip": 1, "truncate": 1, "delete_chunk": 1, "duplicate_chunk": 1, "number_replace": 3, "lines": 2,
             "separators": 1, "nest": 2, "bad_utf8": 1, "toml_value": 6, "insert_random": 1},
    "json": {"bitflip": 1, "truncate": 1, "delete_chunk": 1, "number_replace": 3, "nest": 2, "bad_utf8": 1,
             "json_tree": 8, "insert_random": 1},
    "xml": {"bitflip": 2, "truncate": 2, "delete_chunk": 1, "duplicate_chunk": 1, "number_replace": 6, "lines": 3,
            "nest": 1, "bad_utf8": 1, "separators": 1, "insert_random": 1},
    "binary": {"bitflip": 4, "byte_set": 3, "int_set": 5, "truncate": 3, "delete_chunk": 2, "duplicate_chunk": 2,
               "insert_random": 1, "append_garbage": 1},
}


def mutate(rng: random.Random, data: bytes, kind: str) -> tuple[bytes, list[str]]:
    """Apply 1-3 mutators chosen by the seed kind's weights; returns the bytes and their names."""
    w = WEIGHTS[kind]
    names = rng.choices(list(w), weights=list(w.values()), k=rng.choice((1, 1, 1, 2, 2, 3)))
    for n in names:
        data = MUTATORS[n](rng, data)
        if len(data) > MAX_CASE_BYTES:
            data = data[:MAX_CASE_BYTES]
    return data, names


# -- cases -------------------------------------------------------------------------------
@dataclass
class Case:
    target: str
    number: int
    files: dict[str, bytes]  # relative path -> content
    mutated: str  # which file was mutated
    mutators: list[str]
    seed_name: str


def build_case(target, number: int, master_seed: int = 11) -> Case:
    """Case ``number`` of ``target`` (a :class:`tests.fuzz.targets.Target`): deterministic."""
    rng = random.Random(f"{master_seed}:{target.name}:{number}")
    seeds = target.seeds()
    name = sorted(seeds)[rng.randrange(len(seeds))]
    files = dict(seeds[name])
    which = sorted(f for f in files if f in target.mutable(files))
    pick = which[rng.randrange(len(which))]
    kind = target.kind_of(pick)
    data, names = mutate(rng, files[pick], kind)
    files[pick] = data
    if target.post is not None:
        target.post(rng, files, pick)
    return Case(target.name, number, files, pick, names, name)


def write_case(case: Case, root: Path) -> Path:
    """Write a case's files under ``root`` (emptied first unless it holds the same names)."""
    import shutil

    if root.exists() and sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file()) != sorted(case.files):
        shutil.rmtree(root)
    root.mkdir(parents=True, exist_ok=True)
    for rel, data in case.files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
    return root


# -- the parent: run cases in isolated workers ---------------------------------------------
@dataclass
class Stats:
    target: str
    cases: int = 0
    outcomes: dict[str, int] = field(default_factory=lambda: {k: 0 for k in OUTCOMES})
    unexpected_types: dict[str, int] = field(default_factory=dict)
    defects: list[dict] = field(default_factory=list)  # first few of each kind, with their case numbers
    slowest_s: float = 0.0
    seconds: float = 0.0

    def add(self, rec: dict, keep: int = 20) -> None:
        self.cases += 1
        o = rec["outcome"]
        self.outcomes[o] = self.outcomes.get(o, 0) + 1
        self.slowest_s = max(self.slowest_s, rec.get("elapsed_s", 0.0))
        if o == "unexpected":
            self.unexpected_types[rec["type"]] = self.unexpected_types.get(rec["type"], 0) + 1
        if o in DEFECTS and sum(1 for d in self.defects if d["outcome"] == o) < keep:
            self.defects.append(rec)

    @property
    def n_defects(self) -> int:
        return sum(self.outcomes[k] for k in DEFECTS)

    def to_dict(self) -> dict:
        return {"target": self.target, "cases": self.cases, "outcomes": self.outcomes,
                "unexpected_types": self.unexpected_types, "slowest_s": round(self.slowest_s, 3),
                "seconds": round(self.seconds, 1), "defects": self.defects}


class Worker:
    """One ``tests.fuzz.worker`` subprocess; :meth:`run` sends a case, waits at most ``timeout_s``."""

    def __init__(self, memory_mb: int, master_seed: int) -> None:
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), str(REPO / "src"), os.environ.get("PYTHONPATH", "")]),
                   ERGOCAP_FUZZ_MEMORY_MB=str(memory_mb), ERGOCAP_FUZZ_SEED=str(master_seed),
                   OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", PYTHONWARNINGS="ignore")
        self.p = subprocess.Popen([sys.executable, "-m", "tests.fuzz.worker"], cwd=REPO, env=env,
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, bufsize=0)
        self._buf = b""
        ready = self._line(120.0)
        if ready is None or json.loads(ready).get("ready") is not True:
            self.kill()
            raise RuntimeError("fuzz worker did not start")

    def _line(self, timeout_s: float) -> bytes | None:
        end = time.monotonic() + timeout_s
        while b"\n" not in self._buf:
            left = end - time.monotonic()
            if left <= 0:
                return None
            r, _, _ = select.select([self.p.stdout], [], [], left)
            if not r:
                return None
            chunk = os.read(self.p.stdout.fileno(), 65536)
            if not chunk:
                return None  # the worker died
            self._buf += chunk
        line, self._buf = self._buf.split(b"\n", 1)
        return line

    def run(self, target: str, number: int, timeout_s: float) -> dict:
        t0 = time.monotonic()
        try:
            self.p.stdin.write(f"{target} {number}\n".encode())
        except (BrokenPipeError, OSError):
            return {"target": target, "case": number, "outcome": "crash", "signal": self.p.poll()}
        line = self._line(timeout_s)
        if line is None:
            alive = self.p.poll() is None
            self.kill()
            out = {"target": target, "case": number, "elapsed_s": time.monotonic() - t0}
            out.update({"outcome": "hang"} if alive else {"outcome": "crash", "returncode": self.p.returncode})
            return out
        return json.loads(line)

    def kill(self) -> None:
        if self.p.poll() is None:
            self.p.kill()
        self.p.wait()

    def close(self) -> None:
        try:
            self.p.stdin.close()
            self.p.wait(timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            self.kill()


def run_cases(tasks: list[tuple[str, int]], *, jobs: int = 2, timeout_s: float = 10.0, memory_mb: int = 3072,
              master_seed: int = 11, progress: Callable[[dict[str, Stats]], None] | None = None) -> dict[str, Stats]:
    """Run ``(target, case)`` tasks on ``jobs`` worker subprocesses (a worker is replaced after a hang or crash).

    Returns the statistics per target; ``seconds`` of each is the worker time its cases took.
    """
    import threading

    stats: dict[str, Stats] = {}
    lock = threading.Lock()
    it = iter(tasks)

    def drive() -> None:
        w = Worker(memory_mb, master_seed)
        try:
            while True:
                with lock:
                    task = next(it, None)
                if task is None:
                    return
                t0 = time.monotonic()
                rec = w.run(task[0], task[1], timeout_s)
                dt = time.monotonic() - t0
                if rec["outcome"] in ("hang", "crash"):
                    w = Worker(memory_mb, master_seed)
                with lock:
                    st = stats.setdefault(task[0], Stats(task[0]))
                    st.add(rec)
                    st.seconds += dt
                    n = sum(s.cases for s in stats.values())
                    if progress is not None and n % 2000 == 0:
                        progress(stats)
        finally:
            w.close()

    threads = [threading.Thread(target=drive, daemon=True) for _ in range(max(1, jobs))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return stats


def interleave(targets: list[str], cases: range) -> list[tuple[str, int]]:
    """Tasks ordered case by case across targets (every target advances together)."""
    return [(t, k) for k in cases for t in targets]


def main(argv: list[str]) -> None:
    """``python -m tests.fuzz.engine TARGET CASE [OUT]``: write one case's files (a reproducer)."""
    from .targets import TARGETS

    name, number = argv[0], int(argv[1])
    out = Path(argv[2] if len(argv) > 2 else f"fuzz-{name}-{number}")
    t = TARGETS[name]
    case = build_case(t, number, int(os.environ.get("ERGOCAP_FUZZ_SEED", "11")))
    write_case(case, out)
    print(json.dumps({"target": name, "case": number, "seed": case.seed_name, "mutated": case.mutated,
                      "mutators": case.mutators, "path": str(t.entry(out))}))


if __name__ == "__main__":
    main(sys.argv[1:])
