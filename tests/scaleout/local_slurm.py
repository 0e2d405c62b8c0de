"""A one-node Slurm cluster on this machine, for the scale-out tests: its own MUNGE daemon and
key, slurmctld and slurmd on free localhost ports, every file under one folder.

Nothing of the machine's own configuration is read or changed (``SLURM_CONF`` points the
client commands at ours), and ``stop`` ends every daemon ``start`` began, so a test leaves the
machine as it found it. ``make test-slurm`` installs the Debian packages first.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

PROGRAMS = ("munged", "mungekey", "slurmctld", "slurmd", "sbatch", "srun", "sinfo")


def missing_programs() -> list[str]:
    return [name for name in PROGRAMS if shutil.which(name) is None]


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


class LocalSlurm:
    def __init__(self, root: Path, cpus: int | None = None):
        self.root = Path(root)
        self.cpus = cpus or os.cpu_count() or 1
        self.node = socket.gethostname().split(".")[0]
        self.conf = self.root / "slurm.conf"
        self.munge_socket = self.root / "munge" / "socket"
        self._daemons: list[subprocess.Popen] = []
        self._munged_pid: int | None = None

    @property
    def env(self) -> dict[str, str]:
        return {**os.environ, "SLURM_CONF": str(self.conf)}

    def start(self, timeout_s: float = 60) -> None:
        for folder in ("munge", "state", "spool"):
            (self.root / folder).mkdir(parents=True, exist_ok=True)
        self.root.chmod(0o700)  # munged refuses a key or socket others could reach
        self._start_munge()
        self._write_config()
        for daemon in ("slurmctld", "slurmd"):
            with open(self.root / f"{daemon}.out", "w") as log:  # the child keeps its own copy
                process = subprocess.Popen(
                    [daemon, "-D", "-f", str(self.conf)],
                    stdout=log, stderr=subprocess.STDOUT, env=self.env, start_new_session=True,
                )  # fmt: skip
            self._daemons.append(process)
        self._wait_until_idle(timeout_s)

    def _start_munge(self) -> None:
        munge = self.root / "munge"
        key = munge / "munge.key"
        subprocess.run(["mungekey", "--create", f"--keyfile={key}"], check=True)
        subprocess.run(
            ["munged", "--force", f"--socket={self.munge_socket}", f"--key-file={key}",
             f"--pid-file={munge / 'munged.pid'}", f"--log-file={munge / 'munged.log'}",
             f"--seed-file={munge / 'seed'}"],
            check=True,
        )  # fmt: skip
        self._munged_pid = int((munge / "munged.pid").read_text())

    def _write_config(self) -> None:
        root = self.root
        lines = [
            "ClusterName=stereo-lightning-test",
            f"SlurmctldHost={self.node}(127.0.0.1)",
            "SlurmUser=root",
            "SlurmdUser=root",
            f"SlurmctldPort={_free_port()}",
            f"SlurmdPort={_free_port()}",
            "AuthType=auth/munge",
            "CredType=cred/munge",
            f"AuthInfo=socket={self.munge_socket}",
            f"StateSaveLocation={root / 'state'}",
            f"SlurmdSpoolDir={root / 'spool'}",
            f"SlurmctldPidFile={root / 'slurmctld.pid'}",
            f"SlurmdPidFile={root / 'slurmd.pid'}",
            f"SlurmctldLogFile={root / 'slurmctld.log'}",
            f"SlurmdLogFile={root / 'slurmd.log'}",
            # No cgroups in a container: track processes by their parents, bind nothing.
            "ProctrackType=proctrack/linuxproc",
            "TaskPlugin=task/none",
            "SelectType=select/cons_tres",
            "SelectTypeParameters=CR_CPU",
            "MpiDefault=none",
            "ReturnToService=2",
            "JobAcctGatherType=jobacct_gather/none",
            "AccountingStorageType=accounting_storage/none",
            "MailProg=/bin/true",
            f"NodeName={self.node} NodeAddr=127.0.0.1 CPUs={self.cpus} RealMemory=2048 "
            "State=UNKNOWN",
            f"PartitionName=test Nodes={self.node} Default=YES MaxTime=INFINITE State=UP",
        ]
        self.conf.write_text("\n".join(lines) + "\n")

    def _wait_until_idle(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        state = ""
        while time.monotonic() < deadline:
            for daemon in self._daemons:
                if daemon.poll() is not None:
                    raise RuntimeError(f"{daemon.args[0]} ended: {self.logs()}")
            result = self.command("sinfo", "-h", "-o", "%T")
            state = result.stdout.strip()
            if result.returncode == 0 and state == "idle":
                return
            time.sleep(0.5)
        raise RuntimeError(f"the node is {state or 'unknown'} after {timeout_s} s: {self.logs()}")

    def command(self, *args: str, timeout: float = 60, cwd: Path | None = None, env=None):
        return subprocess.run(
            list(args), capture_output=True, text=True, timeout=timeout, cwd=cwd,
            env={**self.env, **(env or {})},
        )  # fmt: skip

    def sbatch_wait(self, *args: str, cwd: Path, env=None, timeout: float = 600):
        """Submit and block until the job (every task of an array) has ended; the exit status
        is the job's."""
        return self.command("sbatch", "--wait", *args, cwd=cwd, env=env, timeout=timeout)

    def logs(self) -> str:
        tails = []
        for name in ("slurmctld.log", "slurmd.log", "slurmctld.out", "slurmd.out"):
            path = self.root / name
            if path.exists():
                tails.append(f"--- {name}\n" + "\n".join(path.read_text().splitlines()[-15:]))
        return "\n".join(tails)

    def running_pids(self) -> list[int]:
        pids = [d.pid for d in self._daemons if d.poll() is None]
        if self._munged_pid is not None and _alive(self._munged_pid):
            pids.append(self._munged_pid)
        return pids

    def stop(self, timeout_s: float = 30) -> None:
        for daemon in reversed(self._daemons):
            if daemon.poll() is None:
                daemon.send_signal(signal.SIGTERM)
        for daemon in self._daemons:
            try:
                daemon.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                daemon.kill()
                daemon.wait()
        if self._munged_pid is not None and _alive(self._munged_pid):
            os.kill(self._munged_pid, signal.SIGTERM)
            deadline = time.monotonic() + timeout_s
            while _alive(self._munged_pid) and time.monotonic() < deadline:
                time.sleep(0.1)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie (munged daemonised itself, so its parent is init) still answers kill 0.
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False
