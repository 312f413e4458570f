"""How much the Foxglove bridge (and the recorder) slow the lockstep graph, measured in one run.

    tools/wsrun .venv/bin/python tools/bench_foxglove.py [--trials 1000] [--rounds 3] [--algorithm cbhaql]
        [--variants plain,foxglove,foxglove+client,record]

Each variant is the same lockstep graph (``cbharl-launch --compose --executor events``, the
same algorithm, trials and seed: the same trials bit for bit), run ``--rounds`` times,
the variants interleaved (plain, foxglove, ..., plain, foxglove, ...) so that a change of
the machine's load hits them alike:

* ``plain``: the graph alone (the baseline);
* ``foxglove``: with ``--foxglove`` (the bridge advertises every topic; no client connected, so it
  subscribes none);
* ``foxglove+client``: the same, with a WebSocket client of this script subscribed to
  ``/field_scene`` and ``/field_state`` from before the first trial to the end;
* ``record``: with ``--record`` (the recorder writes every topic).

A run's speed is the launcher's trials/min (run.json: from the first trial to the last,
the start-up excluded). Printed: every run, each variant's median, its ratio to plain's
median (the issue's bound for ``foxglove``: at least 0.95), and the load average and CPU
count before and after (on a shared machine the figures move with the others' load: re-run
it idle). Every run has its own ROS domain, so none sees another's graph.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import threading
import time

VARIANTS = ("plain", "foxglove", "foxglove+client", "record")
BASE_DOMAIN = int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)


def free_port() -> int:
    import socket

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


async def _client(port: int, done: threading.Event) -> int:
    """Subscribe /field_scene and /field_state; count the message data frames until ``done``."""
    from websockets.asyncio.client import connect
    from websockets.exceptions import ConnectionClosed

    frames = 0
    async with connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"], max_size=None) as ws:
        subscription = 0
        while not done.is_set():
            try:
                message = await asyncio.wait_for(ws.recv(), 0.5)
            except TimeoutError:
                continue
            except ConnectionClosed:  # the graph stopped
                break
            if isinstance(message, bytes):
                frames += 1
                continue
            op = json.loads(message)
            for channel in op.get("channels", []) if op["op"] == "advertise" else []:
                if channel["topic"] in ("/field_scene", "/field_state"):
                    subscription += 1
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": subscription, "channelId": channel["id"]}]}))
    return frames


def client_thread(port: int, done: threading.Event, result: list) -> threading.Thread:
    def run() -> None:
        while not done.is_set():  # the server comes up with the graph
            try:
                result.append(asyncio.run(_client(port, done)))
                return
            except OSError:
                time.sleep(0.2)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def run_once(variant: str, args, domain: int, folder: pathlib.Path) -> dict:
    out = folder / f"{variant}-{domain}"
    options = []
    port = free_port()
    if variant.startswith("foxglove"):
        options = ["--foxglove", str(port)]
    elif variant == "record":
        options = ["--record", str(out / "run.mcap")]
    argv = [sys.executable, "-m", "cbharl_bringup.ros.launch", "--algorithm", args.algorithm, "--trials", str(args.trials),
            "--seed", str(args.seed), "--compose", "--executor", "events", "--quiet", "--out", str(out), *options]  # fmt: skip
    done, frames = threading.Event(), []
    thread = client_thread(port, done, frames) if variant == "foxglove+client" else None
    started = time.monotonic()
    result = subprocess.run(argv, env=os.environ | {"ROS_DOMAIN_ID": str(domain)}, capture_output=True, text=True)
    done.set()
    if thread is not None:
        thread.join(timeout=10)
    if result.returncode != 0:
        raise SystemExit(f"bench_foxglove: {variant} failed (exit {result.returncode}): {result.stderr.strip()[-500:]}")
    run = json.loads((out / "run.json").read_text())
    return {"variant": variant, "trials_per_minute": run["trials_per_minute"], "wall_s": round(time.monotonic() - started, 1),
            "client_frames": frames[0] if frames else None}  # fmt: skip


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} CPUs"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=1000)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--algorithm", default="cbhaql", choices=("q", "haql", "cbhaql", "cbr"))
    parser.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated, from " + ", ".join(VARIANTS))
    args = parser.parse_args(argv)
    variants = args.variants.split(",")
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown or "plain" not in variants:
        parser.error(f"--variants {args.variants}: expected plain and any of {', '.join(VARIANTS)}")
    print(f"bench_foxglove: {args.algorithm}, {args.trials} lockstep trials, seed {args.seed}, --compose --executor events; "
          f"{args.rounds} rounds of {', '.join(variants)}")  # fmt: skip
    print(f"before: {load()}")
    runs = []
    with tempfile.TemporaryDirectory(prefix="bench_foxglove-") as tmp:
        for round_ in range(args.rounds):
            for k, variant in enumerate(variants):
                domain = (BASE_DOMAIN + 1 + round_ * len(variants) + k) % 100 + 1
                runs.append(run_once(variant, args, domain, pathlib.Path(tmp)))
                extra = f", {runs[-1]['client_frames']} frames to the client" if runs[-1]["client_frames"] is not None else ""
                print(f"  round {round_ + 1} {variant:16s} {runs[-1]['trials_per_minute']:8.1f} trials/min "
                      f"(run {runs[-1]['wall_s']} s{extra})", flush=True)  # fmt: skip
    print(f"after: {load()}")
    medians = {v: statistics.median(r["trials_per_minute"] for r in runs if r["variant"] == v) for v in variants}
    print(f"{'variant':16s} {'median trials/min':>18s} {'ratio to plain':>15s}")
    for variant in variants:
        print(f"{variant:16s} {medians[variant]:18.1f} {medians[variant] / medians['plain']:15.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
