"""Runs one command as several `jax.distributed` processes on this machine
(the environment `cplanner_jax.cli.initialize_distributed` reads)."""

import socket
import subprocess


def run_processes(command: list[str], count: int, env: dict,
                  cwd=None, timeout: float = 600) -> list[str]:
  """Each process's output (stdout and stderr); asserts every one exited
  0, showing the tail of a failed one's output."""
  with socket.socket() as s:
    s.bind(('127.0.0.1', 0))
    port = s.getsockname()[1]
  processes = []
  for index in range(count):
    process_env = dict(env, CPLANNER_COORDINATOR=f'127.0.0.1:{port}',
                       CPLANNER_NUM_PROCESSES=str(count),
                       CPLANNER_PROCESS_ID=str(index))
    processes.append(subprocess.Popen(
        command, cwd=cwd, env=process_env, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True))
  outputs = [p.communicate(timeout=timeout)[0] for p in processes]
  for process, output in zip(processes, outputs):
    assert process.returncode == 0, output[-4000:]
  return outputs
