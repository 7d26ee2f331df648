"""A dataset on object storage (issue 23, read side) against its local copy, on a loopback S3 server.

    python benchmarks/bench_storage.py [--dataset DATASET] [--frames 400] [--batches 16] [--repeat 1]

The script starts moto's S3 server (``moto.server.ThreadedMotoServer`` on 127.0.0.1, in a
process of its own so that its work does not share the benchmark's interpreter), uploads the
dataset with ``pyarrow.fs.copy_files`` and measures, printing every figure beside its local
counterpart:

- **random image reads**: ``Dataset.image`` of ``--frames`` random frames (training copies and
  full-size), each read through a counting forwarder (``tests/storage/proxy.py``), which counts
  the requests on the wire: GETs per frame after each file's opening, and the time per frame;
- **the server**: sequential ranged GETs per second through pyarrow, which bounds a loader that
  reads one frame per request;
- **the policy loader** (``tds.loader(80, num_workers=2)``, ``--layout``), the same batches from
  the local copy, from the bucket without a cache, and from the bucket with ``cache_dir`` (its
  first epoch fills the cache, the second reads it): samples per second after the first batch,
  the ratio to the local copy, the seconds to the first batch;
- **a distant store**: the bucket behind ``--latency`` ms per request (the forwarder holds each
  request that long), without a cache, its batches' frames fetched one at a time
  (``fetch_threads=1``) and 16 at once (the default): what a loader does against a store whose
  requests take tens of milliseconds, as S3's and GCS's do.

Without ``--dataset`` it makes one: 3 synthetic one-minute episodes (``synth``), converted with
256x128 training copies and chained. A dataset without chain tables is read with
``chain_ratio=0``: on object storage the policy does not chain on the fly (docs/CLUSTER.md).
"""

from __future__ import annotations

import sys as _sys
from pathlib import Path as _Path

_sys.path.insert(0, str(_Path(__file__).resolve().parent.parent))  # measure this checkout

import argparse
import os
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import torch

from huron_data.format.reader import Dataset
from huron_data.storage.location import resolve
from huron_data.torchdata import PolicyDataset
from tests.storage.proxy import CountingProxy

_SERVER = """
import logging, sys
from moto.server import ThreadedMotoServer
logging.getLogger("werkzeug").setLevel(logging.ERROR)
server = ThreadedMotoServer(ip_address="127.0.0.1", port=int(sys.argv[1]), verbose=False)
server.start()
print("ready", flush=True)
sys.stdin.read()  # until the benchmark closes it
server.stop()
"""


def store(endpoint: str) -> dict[str, str]:
    """The storage options of the server at ``endpoint``: a request may take 30 s (the SDK's 3 s without a byte is
    short for a loopback server on a loaded 2-core machine, with 32 requests in flight)."""
    return {"endpoint_url": endpoint, "request_timeout": "30"}


@contextmanager
def s3_server() -> Iterator[str]:
    """moto's S3 server on a free port of 127.0.0.1, in its own process; its endpoint URL."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen(
        [sys.executable, "-c", _SERVER, str(port)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready", "moto did not start"
        yield f"http://127.0.0.1:{port}"
    finally:
        assert proc.stdin is not None
        proc.stdin.close()
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(30)


def make_dataset(base: Path) -> Path:
    """3 synthetic one-minute episodes, converted with 256x128 copies of the spherical camera, and chained."""
    from huron_data.convert import ConvertOptions, run_convert
    from huron_data.processors.chain import ChainOptions, run_chain
    from huron_data.sim.synth import synthesize

    bags = synthesize(base / "synth", episodes=3, minutes=1.0, seed=0, fmt="ros1", workers=2, progress=False)
    root = base / "ds"
    run_convert(root, ConvertOptions(inputs=bags, image_sizes={"spherical": (256, 128)}, workers=2), progress=False)
    run_chain(root, ChainOptions(), progress=False)
    return root


def upload(root: Path, url: str, endpoint: str) -> tuple[int, float]:
    """``root`` copied to ``url`` (``pyarrow.fs.copy_files``); its bytes and the seconds it took."""
    import pyarrow.fs as pafs

    where = resolve(url, store(endpoint))
    size = sum(p.stat().st_size for p in root.rglob("*") if p.is_file())
    t = time.perf_counter()
    pafs.copy_files(str(root), where.path, destination_filesystem=where.filesystem)
    return size, time.perf_counter() - t


def random_reads(local: Dataset, url: str, proxy: CountingProxy, n: int, seed: int = 0) -> list[str]:
    """GETs per frame and time per frame of ``n`` random frames of each size, from the bucket and the local copy."""
    remote = Dataset(url, storage_options=store(proxy.url))
    rng = np.random.default_rng(seed)
    lines = []
    for size, camera in (("small", "spherical"), ("full", "spherical")):
        picks = []
        for _ in range(n):
            eid = local.episode_ids[int(rng.integers(len(local.episode_ids)))]
            picks.append((eid, int(rng.integers(local.frames(eid, camera).num_rows))))
        for eid in local.episode_ids:  # open each file first: its HEAD, episode.json and frames.parquet
            remote.image(eid, camera, 0, size=size)
            local.image(eid, camera, 0, size=size)
        proxy.reset()
        t = time.perf_counter()
        got = [remote.image(eid, camera, i, size=size) for eid, i in picks]
        t_remote = (time.perf_counter() - t) / n
        counts, ranges, received = dict(proxy.counts), proxy.ranges, proxy.received
        t = time.perf_counter()
        want = [local.image(eid, camera, i, size=size) for eid, i in picks]
        t_local = (time.perf_counter() - t) / n
        assert got == want, "the bucket's frames differ from the local copy's"
        gets = counts.get("GET", 0)
        others = {k: v for k, v in counts.items() if k != "GET"}
        mean_bytes = sum(len(b) for b in got) / n
        lines.append(
            f"{size + ' ' + camera:18s} {n:6d} frames  {gets / n:5.2f} GET/frame ({gets} GETs, {ranges} ranged, other "
            f"requests: {others or 'none'})  {t_remote * 1e3:6.2f} ms/frame vs {t_local * 1e6:5.1f} us local  "
            f"({mean_bytes / 1e3:.1f} kB/frame, {received / gets / 1e3:.1f} kB/GET on the wire)"
        )
    return lines


def server_rate(url: str, endpoint: str, rel: str, seconds: float = 3.0) -> float:
    """Sequential ranged GETs per second of 8 kB through pyarrow to the server (no huron-data in between)."""
    where = resolve(f"{url}/{rel}", store(endpoint))
    f = where.filesystem.open_input_file(where.path)
    size, n, rng = f.size(), 0, np.random.default_rng(1)
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        f.read_at(8000, int(rng.integers(0, size - 8000)))
        n += 1
    return n / (time.perf_counter() - t0)


def rate_of(loader: Iterable[dict[str, torch.Tensor]]) -> tuple[float, float]:
    """Samples per second of ``loader`` after its first batch, and the seconds to that first batch."""
    t_start = time.perf_counter()
    it = iter(loader)
    next(it)
    t0, n = time.perf_counter(), 0
    for batch in it:
        n += len(next(iter(batch.values())))
    return n / (time.perf_counter() - t0), t0 - t_start


def policy(root: str | Path | Dataset, layout: str, chain: bool, **kwargs: Any) -> PolicyDataset:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # no pedestrians table, or no chain: said once in the header
        return PolicyDataset(root, split="all", layout=layout, **({} if chain else {"chain_ratio": 0.0}), **kwargs)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", help="a converted dataset with training copies (default: a synthetic one)")
    ap.add_argument("--frames", type=int, default=400, help="random frames read per size")
    ap.add_argument("--batches", type=int, default=16, help="timed batches per loader configuration (+1 warm-up)")
    ap.add_argument("--batch-size", type=int, default=80)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--layout", default="sacson", choices=["sacson", "default"])
    ap.add_argument("--repeat", type=int, default=1, help="rounds of the loader configurations (medians reported)")
    ap.add_argument("--latency", type=float, default=20.0, help="ms each request of the distant store is held")
    ap.add_argument("--latency-batches", type=int, default=10, help="timed batches against the distant store")
    args = ap.parse_args(argv)
    for key in ("AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY"):
        os.environ.setdefault(key, "testing")  # moto accepts any
    os.environ.setdefault("AWS_REGION", "us-east-1")
    print(
        f"cpus: {os.cpu_count()}, load average: {os.getloadavg()[0]:.2f}, torch {torch.__version__}, workers "
        f"{args.workers}, batch {args.batch_size}, {args.batches} timed batches, {args.repeat} round(s), layout "
        f"{args.layout}"
    )
    with tempfile.TemporaryDirectory() as tmp, s3_server() as endpoint:
        root = Path(args.dataset) if args.dataset else make_dataset(Path(tmp))
        local = Dataset(root)
        import boto3

        boto3.client("s3", endpoint_url=endpoint).create_bucket(Bucket="huron-bench")
        url = "s3://huron-bench/ds"
        size, seconds = upload(root, url, endpoint)
        print(
            f"dataset {root}: {len(local.episode_ids)} episodes, {size / 1e6:.1f} MB uploaded to {url} at {endpoint} "
            f"in {seconds:.1f} s ({size / 1e6 / seconds:.0f} MB/s)"
        )
        host, port = endpoint.removeprefix("http://").rsplit(":", 1)
        proxy = CountingProxy((host, int(port)))
        print("\nrandom Dataset.image reads (requests counted on the wire, after each file's first read)")
        for line in random_reads(local, url, proxy, args.frames):
            print("  " + line)
        eid = local.episode_ids[0]
        small = local.frames(eid, "spherical")["small_file"][0].as_py()
        print(f"  the server alone: {server_rate(url, endpoint, f'episodes/{eid}/{small}'):.0f} sequential GET/s")

        chain = policy(root, args.layout, True).lengths[1] > 0
        remote_chain = policy(url, args.layout, True, storage_options=store(endpoint)).lengths[1] > 0
        chain = chain and remote_chain
        if not chain:
            print("  (the dataset has no chain tables: the policy is read with chain_ratio=0 from both copies)")
        n = args.batches + 1
        options = store(endpoint)
        # the loader through the counting forwarder, once: GETs per image it reads (a frame that two samples of a
        # batch read is fetched once) and per distinct frame of each batch
        counted = policy(url, args.layout, chain, storage_options=store(proxy.url))
        loader = counted.loader(args.batch_size, num_batches=2, num_workers=args.workers, seed=1)
        sampled = list(counted.batch_sampler(args.batch_size, num_batches=2, seed=1))
        proxy.reset()
        images = sum(len(counted._frames_of(b)) for b in sampled)
        distinct = sum(len(set(counted._frames_of(b))) for b in sampled)
        for _ in loader:
            pass
        gets = proxy.counts.get("GET", 0)
        proxy.close()

        results: dict[str, list[tuple[float, float]]] = {}
        for rnd in range(args.repeat):
            cache = Path(tmp) / f"cache{rnd}"
            configs = {
                "local copy": lambda: policy(root, args.layout, chain),
                "bucket, no cache": lambda: policy(url, args.layout, chain, storage_options=options),
            }
            for name, make in configs.items():
                tds = make()
                r = rate_of(tds.loader(args.batch_size, num_batches=n, num_workers=args.workers, seed=rnd))
                results.setdefault(name, []).append(r)
                print(f"round {rnd + 1}  {name:36s} {r[0]:8.1f} samples/s, first batch {r[1]:5.2f} s", flush=True)
            cached = policy(url, args.layout, chain, storage_options=options, cache_dir=cache, cache_bytes=8 << 30)
            for name in ("bucket, cache: 1st epoch (filling)", "bucket, cache: 2nd epoch"):
                r = rate_of(cached.loader(args.batch_size, num_batches=n, num_workers=args.workers, seed=rnd))
                results.setdefault(name, []).append(r)
                print(f"round {rnd + 1}  {name:36s} {r[0]:8.1f} samples/s, first batch {r[1]:5.2f} s", flush=True)
            held = sum(p.stat().st_size for p in cache.glob("*.range"))
            print(f"          the cache holds {held / 1e6:.1f} MB after the two epochs")
            shutil.rmtree(cache, ignore_errors=True)
        distant: dict[str, tuple[float, float, int]] = {}
        with CountingProxy((host, int(port)), delay=args.latency / 1e3) as slow:
            for threads in (1, 16):
                ds = Dataset(url, storage_options=store(slow.url), fetch_threads=threads)
                tds = policy(ds, args.layout, chain)
                loader = tds.loader(args.batch_size, num_batches=args.latency_batches + 1, num_workers=args.workers)
                slow.reset()
                got = rate_of(loader)
                name = f"{args.latency:g} ms per request, fetch_threads={threads}"
                distant[name] = (*got, slow.most_waiting)
                print(f"          {name:36s} {got[0]:8.1f} samples/s, first batch {got[1]:5.2f} s", flush=True)
    med = {name: statistics.median(r for r, _ in v) for name, v in results.items()}
    first = {name: statistics.median(f for _, f in v) for name, v in results.items()}
    base = med["local copy"]
    print(f"\npolicy loader, {args.layout} layout: {'samples/s':>10s} {'vs local':>9s} {'first batch s':>14s}")
    for name, rate in med.items():
        print(f"  {name:36s} {rate:10.1f} {rate / base:8.2f}x {first[name]:14.2f}")
    for name, (rate, start, most) in distant.items():
        print(f"  bucket, {name:28s} {rate:10.1f} {rate / base:8.2f}x {start:14.2f}   (at most {most} in flight)")
    print(
        f"  through the counting forwarder the loader made {gets} GETs for {images} images of {distinct} distinct "
        f"frames per batch: {gets / distinct:.2f} GET per frame, {gets / images:.2f} per image read"
    )


if __name__ == "__main__":
    main()
