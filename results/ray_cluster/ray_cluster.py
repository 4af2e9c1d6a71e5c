"""The multi-node check of the Ray backend on one machine: a Ray head and a second Ray node as separate
processes, a profile submitted to that cluster, the stages seen on both nodes, and (``--kill``) the Ray worker
running stage 1 killed with SIGKILL mid-stage, then retried.

    python results/ray_cluster/ray_cluster.py --out runs/ray_cluster [--profile smoke] [--kill] [--client]
                                     [--expect-sha 7c56f1f6]

1. ``ray start --head --block --num-cpus 1 --node-name head`` and ``ray start --address HEAD --block
   --num-cpus 1 --node-name second`` (each its own process tree, in a private ``--temp-dir``; ``--block``
   ties each node's processes to the ``ray start`` process, so stopping that process by its id stops exactly
   that node: nothing here runs ``ray stop``, which would stop every Ray process on the machine);
2. ``python -m mmots reproduce --profile P --out OUT/run --backend ray --address HEAD`` (the wall time
   measured around it; with ``--client`` the address is ``ray://127.0.0.1:10001``, through Ray Client);
3. with ``--kill``: as soon as stage 1's task runs, its worker process (``ray.util.state.list_tasks``: the
   task ``mmots sac seed 0``) gets SIGKILL; Ray retries the task (``max_retries``), which resumes in the
   stage's ``.partial`` directory;
4. reads ``OUT/run/run.json`` (each stage's Ray node id) and names the nodes (``ray.util.state.list_nodes``),
   prints which node ran what, and checks that both nodes ran stages and, with ``--expect-sha``, that
   ``table2.csv``'s SHA-256 starts with it. Writes ``OUT/ray_cluster.json``; exit status 1 when a check fails.

Every node is this machine, so ``OUT`` is on storage both see; on a real cluster it must be shared (NFS).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

PORT = 6391
#: Ray Client's port: outside the workers' default range (10002-19999), which Ray refuses to overlap
CLIENT_PORT = 10001
DASHBOARD_PORT = 8271


def _ray_cli() -> str:
    return str(Path(sys.executable).with_name("ray"))


def start_node(args: list[str], log: Path) -> subprocess.Popen[bytes]:
    """``ray start ... --block`` as a child process (its node's processes die with it)."""
    return subprocess.Popen(
        [_ray_cli(), "start", "--block", "--disable-usage-stats", *args],
        stdout=log.open("wb"),
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )


def wait_for_nodes(
    address: str, n: int, timeout_s: float = 300, procs: Sequence[subprocess.Popen[bytes]] = ()
) -> list[dict]:
    from ray.util.state import list_nodes

    deadline = time.monotonic() + timeout_s
    while True:
        for p in procs:  # a node that failed to start (its log says why) is not waited for
            if p.poll() is not None:
                raise RuntimeError(f"a `ray start` exited with status {p.returncode}; see its log in OUT")
        try:
            nodes = [n_ for n_ in list_nodes(address=address) if n_.state == "ALIVE"]
            if len(nodes) >= n:
                return [
                    {"node_id": x.node_id, "node_name": x.node_name, "resources": x.resources_total}
                    for x in nodes
                ]
        except Exception:  # the dashboard is still starting
            pass
        if time.monotonic() > deadline:
            raise TimeoutError(f"fewer than {n} Ray nodes alive after {timeout_s} s")
        time.sleep(2)


def kill_stage_worker(address: str, task_name: str, report: dict, stop: threading.Event) -> None:
    """SIGKILL the worker process of the first attempt of ``task_name`` once it is running."""
    from ray.util.state import list_tasks

    while not stop.is_set():
        try:
            tasks = list_tasks(address=address, filters=[("name", "=", task_name), ("state", "=", "RUNNING")])
        except Exception:
            tasks = []
        for t in tasks:
            if t.worker_pid and t.attempt_number == 0:
                time.sleep(3.0)  # mid-stage: let it train a little first
                os.kill(int(t.worker_pid), signal.SIGKILL)
                report["killed"] = {"task": task_name, "worker_pid": int(t.worker_pid), "node_id": t.node_id}
                print(
                    f"ray_cluster: killed the worker (pid {t.worker_pid}) running {task_name!r}", flush=True
                )
                return
        time.sleep(0.5)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, help="a new directory for the run, the node logs and the report")
    ap.add_argument("--profile", default="smoke")
    ap.add_argument("--kill", action="store_true", help="SIGKILL the Ray worker running stage 1 once")
    ap.add_argument("--client", action="store_true", help="submit through Ray Client (ray://) instead")
    ap.add_argument("--expect-sha", default=None, help="the start of table2.csv's expected SHA-256")
    args = ap.parse_args(argv)
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=False)
    temp_dir = f"/tmp/ray_mmots_{os.getpid()}"  # short: Ray's socket paths must fit in 107 bytes
    address = f"127.0.0.1:{PORT}"
    submit = f"ray://127.0.0.1:{CLIENT_PORT}" if args.client else address
    report: dict = {"profile": args.profile, "address": address, "submitted_to": submit}
    nodes: list[subprocess.Popen[bytes]] = []
    try:
        t0 = time.perf_counter()
        nodes.append(
            start_node(
                [
                    "--head",
                    f"--port={PORT}",
                    "--num-cpus=1",
                    "--node-name=head",
                    f"--temp-dir={temp_dir}",
                    "--include-dashboard=true",
                    f"--dashboard-port={DASHBOARD_PORT}",
                    f"--ray-client-server-port={CLIENT_PORT}",
                ],
                out / "head.log",
            )
        )
        wait_for_nodes(address, 1, procs=nodes)
        nodes.append(
            start_node([f"--address={address}", "--num-cpus=1", "--node-name=second"], out / "second.log")
        )
        report["nodes"] = wait_for_nodes(address, 2, procs=nodes)
        report["cluster_start_s"] = time.perf_counter() - t0
        names = {n["node_id"]: n["node_name"] for n in report["nodes"]}
        print(
            f"ray_cluster: {len(names)} nodes up in {report['cluster_start_s']:.1f} s: {sorted(names.values())}"
        )

        stop = threading.Event()
        killer = None
        if args.kill:
            killer = threading.Thread(
                target=kill_stage_worker, args=(address, "mmots sac seed 0", report, stop), daemon=True
            )
            killer.start()
        cmd = [
            sys.executable,
            "-m",
            "mmots",
            "reproduce",
            "--profile",
            args.profile,
            "--out",
            str(out / "run"),
            "--backend",
            "ray",
            "--address",
            submit,
            "--quiet",
        ]
        t0 = time.perf_counter()
        rc = subprocess.run(
            cmd, stdout=(out / "reproduce.log").open("wb"), stderr=subprocess.STDOUT
        ).returncode
        report["reproduce_wall_s"] = time.perf_counter() - t0
        stop.set()
        report["reproduce_rc"] = rc
        if rc != 0:
            print(f"ray_cluster: reproduce failed (exit {rc}); see {out / 'reproduce.log'}")
            return 1
        run = json.loads((out / "run" / "run.json").read_text())
        report["stages"] = [
            {**s, "node_name": names.get(s["node"].removeprefix("ray:"), s["node"])} for s in run["stages"]
        ]
        for s in report["stages"]:
            print(f"  {s['stage']:5s} {s['dir']:20s} {s['node_name']:8s} {s['seconds']:6.1f} s")
        sha = hashlib.sha256((out / "run" / "table2.csv").read_bytes()).hexdigest()
        report["table2_sha256"] = sha
        used = {s["node_name"] for s in report["stages"]}
        report["checks"] = {
            "stages_on_both_nodes": used == set(names.values()),
            "table2_sha_matches": args.expect_sha is None or sha.startswith(args.expect_sha),
            "worker_killed": (not args.kill) or "killed" in report,
        }
        print(
            f"ray_cluster: reproduce {report['reproduce_wall_s']:.1f} s, table2.csv sha256 {sha[:16]}, "
            f"checks {report['checks']}"
        )
        return 0 if all(report["checks"].values()) else 1
    finally:
        for p in reversed(nodes):  # the `ray start --block` processes this script started, by their ids
            p.send_signal(signal.SIGTERM)
        for p in reversed(nodes):
            try:
                p.wait(60)
            except subprocess.TimeoutExpired:
                p.kill()
        (out / "ray_cluster.json").write_text(json.dumps(report, indent=2, default=str) + "\n")


if __name__ == "__main__":
    sys.exit(main())
