"""Limits before work: a 150 MB single-line header and a 150 MB single field, each
uploaded over HTTP to a real server, must be answered 422 in under 2 s with the
server's RSS growing by less than 200 MB; an anonymous upload is answered 401
after a small prefix of its body.

Run: ``.venv/bin/python bench/bench_limits.py [--mb 150]``.
Prints a markdown table and writes ``bench/out/limits.json``.
"""

from __future__ import annotations

import argparse
import json
import select
import socket
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import urlsplit

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench.common import api_key, machine, peak_rss_mib, rss_mib, server  # noqa: E402

BOUNDARY = "exotuneBenchBoundary7d1f"
CHUNK = 1 << 20


def multipart_parts(file_body: Iterator[bytes], size: int, task: str = "vertical"):
    """(content_length, chunks) of a multipart body: a task field and one file part."""
    head = (
        f'--{BOUNDARY}\r\nContent-Disposition: form-data; name="task"\r\n\r\n{task}\r\n'
        f'--{BOUNDARY}\r\nContent-Disposition: form-data; name="file"; filename="big.csv"\r\n'
        "Content-Type: text/csv\r\n\r\n"
    ).encode()
    tail = f"\r\n--{BOUNDARY}--\r\n".encode()

    def chunks() -> Iterator[bytes]:
        yield head
        yield from file_body
        yield tail

    return len(head) + size + len(tail), chunks()


def post_raw(
    base: str,
    path: str,
    headers: dict[str, str],
    length: int,
    chunks: Iterator[bytes],
    *,
    pause_s: float = 0.0,
    timeout: float = 60.0,
    content_type: str = f"multipart/form-data; boundary={BOUNDARY}",
    chunked: bool = False,
) -> dict:
    """POST over a raw socket, sending ``chunks`` until the server answers (or all is
    sent). Returns the status, the answer, seconds until it came, bytes sent.

    ``chunked``: no Content-Length (``length`` is ignored), each piece sent as one chunk
    of ``Transfer-Encoding: chunked``."""
    u = urlsplit(base)
    sock = socket.create_connection((u.hostname, u.port), timeout=timeout)
    framing = "Transfer-Encoding: chunked" if chunked else f"Content-Length: {length}"
    lines = [f"POST {path} HTTP/1.1", f"Host: {u.hostname}:{u.port}", framing]
    lines += [f"Content-Type: {content_type}", *(f"{k}: {v}" for k, v in headers.items())]
    t0 = time.perf_counter()
    sock.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
    sent = 0
    answered = None
    try:
        for c in chunks:
            r, _, _ = select.select([sock], [], [], pause_s)
            if r:
                answered = time.perf_counter() - t0
                break
            sock.sendall(b"%x\r\n%s\r\n" % (len(c), c) if chunked else c)
            sent += len(c)
    except (BrokenPipeError, ConnectionResetError):
        pass
    reply = b""
    sock.settimeout(timeout)
    try:
        while b"\r\n\r\n" not in reply or not _complete(reply):
            got = sock.recv(65536)
            if not got:
                break
            reply += got
    except (ConnectionResetError, TimeoutError):
        pass
    if answered is None:
        answered = time.perf_counter() - t0
    sock.close()
    status = int(reply.split(b" ", 2)[1]) if reply.startswith(b"HTTP/") else None
    body = reply.split(b"\r\n\r\n", 1)[1] if b"\r\n\r\n" in reply else b""
    return {"status": status, "body": body, "seconds": answered, "sent": sent}


def _complete(reply: bytes) -> bool:
    head, _, body = reply.partition(b"\r\n\r\n")
    for line in head.split(b"\r\n"):
        if line.lower().startswith(b"content-length:"):
            return len(body) >= int(line.split(b":")[1])
    return False


def repeat_bytes(unit: bytes, total: int, first: bytes = b"") -> Iterator[bytes]:
    yield first
    left = total - len(first)
    block = unit * (CHUNK // len(unit))
    while left > 0:
        piece = block[:left]
        yield piece
        left -= len(piece)


def bench(mb: int) -> dict:
    size = mb * 10**6
    header = b"time_s,angle_deg,biceps_effort,triceps_effort\n0,30,20,10\n"
    cases = {
        f"{mb} MB single-line header `a,a,a,...`": lambda: repeat_bytes(b"a,", size),
        f"{mb} MB single field": lambda: repeat_bytes(b"x", size, first=header + b'0.05,"'),
    }
    out: dict[str, dict] = {}
    with server() as (base, proc):
        key = api_key(base)
        pid = httpx.post(
            f"{base}/api/v1/patients", json={"code": "LIMITS"}, headers={"X-API-Key": key}
        ).json()["id"]
        path = f"/api/v1/patients/{pid}/sessions"
        for name, body in cases.items():
            before = rss_mib(proc.pid)
            length, chunks = multipart_parts(body(), size)
            r = post_raw(base, path, {"X-API-Key": key}, length, chunks)
            after = peak_rss_mib(proc.pid)
            errors = json.loads(r["body"] or b"{}").get("errors", [])
            out[name] = {
                "status": r["status"],
                "seconds": r["seconds"],
                "sent_mb": r["sent"] / 1e6,
                "rss_growth_mib": after - before,
                "code": errors[0]["code"] if errors else None,
                "row": errors[0].get("row") if errors else None,
            }
        length, chunks = multipart_parts(repeat_bytes(b"0,30,20,10\n", size), size)
        r = post_raw(base, path, {}, length, chunks, pause_s=0.05)
        out["anonymous upload, sent slowly"] = {
            "status": r["status"],
            "seconds": r["seconds"],
            "sent_mb": r["sent"] / 1e6,
        }
        out["server RSS after start (MiB)"] = {"rss": rss_mib(proc.pid)}
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--mb", type=int, default=150)
    args = ap.parse_args()
    res = bench(args.mb)
    Path(__file__).parent.joinpath("out").mkdir(exist_ok=True)
    Path(__file__).parent.joinpath("out", "limits.json").write_text(
        json.dumps({"machine": machine(), **res}, indent=1)
    )
    print(f"machine: {machine()}\n")
    print("| case | answer | time | sent before the answer | server RSS growth | target |")
    print("|---|---|---|---|---|---|")
    for name, r in res.items():
        if "status" not in r:
            continue
        ans = f"{r['status']} {r.get('code') or ''}" + (f" row {r['row']}" if r.get("row") else "")
        growth = f"{r['rss_growth_mib']:.0f} MiB" if "rss_growth_mib" in r else ""
        target = "401 after a prefix" if "anonymous" in name else "422 < 2 s, < 200 MB"
        print(
            f"| {name} | {ans} | {r['seconds']:.2f} s | {r['sent_mb']:.1f} MB | {growth} | {target} |"
        )


if __name__ == "__main__":
    main()
