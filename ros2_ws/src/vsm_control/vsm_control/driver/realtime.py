"""Real-time settings of the driver's cycle thread (config/can_bus.yaml `cycle`), applied from
inside that thread when it starts. Each setting the OS refuses is logged with the reason and the
thread runs on without it: the rig's safety never depends on them, only the timing does.

  timer_slack_ns        prctl(PR_SET_TIMERSLACK): how late the kernel may wake the thread from a
                        sleep to batch wake-ups (Linux default 50 us)
  sched_fifo_priority   SCHED_FIFO at this priority (0: leave the default policy); needs CAP_SYS_NICE
  cpu_affinity          pin the thread to these CPUs (empty: leave as inherited)
  mlockall              mlockall(MCL_CURRENT | MCL_FUTURE) via libc: no page of the process is paged
                        out (a page fault in the cycle costs milliseconds); needs CAP_IPC_LOCK or a
                        large enough RLIMIT_MEMLOCK (/etc/security/limits.conf memlock); process-wide,
                        undone (munlockall) when the cycle thread ends
  gil_switch_interval   sys.setswitchinterval while the cycle runs (Python's 5 ms default would let
                        another thread keep the GIL for most of a 2 ms period); restored at the end
  gc_freeze             gc.freeze(): the long-lived objects (object dictionaries, ...) leave the GC's scans
                        while the cycle runs; gc.unfreeze() when it ends (frozen garbage is never
                        collected: a stopped node's rclpy context would keep its DDS participant)
"""
from __future__ import annotations

import ctypes
import gc
import logging
import os
import sys
import threading
from dataclasses import dataclass, field

from vsm_control.canbus.config import BusConfig

logger = logging.getLogger(__name__)

PR_SET_TIMERSLACK = 29          # linux/prctl.h
MCL_CURRENT, MCL_FUTURE = 1, 2  # sys/mman.h
POLICY_NAMES = {getattr(os, n): n for n in ("SCHED_OTHER", "SCHED_FIFO", "SCHED_RR", "SCHED_BATCH", "SCHED_IDLE")
                if hasattr(os, n)}


@dataclass
class ThreadSettings:
    """What was applied to the calling thread, what was refused (with why), and what to restore."""

    applied: list[str] = field(default_factory=list)
    refused: list[str] = field(default_factory=list)
    previous_switch_interval: float | None = None
    locked_memory: bool = False
    frozen: bool = False
    #: what is in force in the thread after applying: e.g. "SCHED_FIFO 50" or "SCHED_OTHER"
    policy: str = ""
    affinity: tuple[int, ...] = ()


_memory_lock = threading.Lock()
_memory_lockers = 0             # cycle threads that hold mlockall (it is process-wide)


def _libc() -> ctypes.CDLL:
    return ctypes.CDLL("libc.so.6", use_errno=True)


def _check(result: int) -> None:
    if result != 0:
        errno = ctypes.get_errno()
        raise OSError(errno, os.strerror(errno))


def policy_in_force() -> str:
    """The calling thread's scheduling policy and priority, e.g. "SCHED_FIFO 50"."""
    policy = os.sched_getscheduler(0)
    name = POLICY_NAMES.get(policy, f"policy {policy}")
    priority = os.sched_getparam(0).sched_priority
    return f"{name} {priority}" if priority else name


def apply_cycle_thread_settings(cfg: BusConfig, switch_interval: float) -> ThreadSettings:
    """Apply cfg's real-time settings to the calling thread and the GIL switch interval [s]."""
    global _memory_lockers
    out = ThreadSettings()

    def refused(what: str, exc: BaseException) -> None:
        out.refused.append(f"{what}: {type(exc).__name__}: {exc}")
        logger.warning("cycle thread runs without %s (%s: %s)", what, type(exc).__name__, exc)

    try:
        _check(_libc().prctl(PR_SET_TIMERSLACK, ctypes.c_ulong(cfg.timer_slack_ns), 0, 0, 0))
        out.applied.append(f"timer slack {cfg.timer_slack_ns} ns")
    except (OSError, AttributeError) as exc:
        refused(f"timer slack {cfg.timer_slack_ns} ns", exc)
    if cfg.sched_fifo_priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(cfg.sched_fifo_priority))
            out.applied.append(f"SCHED_FIFO priority {cfg.sched_fifo_priority}")
        except (OSError, AttributeError) as exc:
            refused(f"SCHED_FIFO priority {cfg.sched_fifo_priority}", exc)
    if cfg.cpu_affinity:
        try:
            os.sched_setaffinity(0, cfg.cpu_affinity)      # 0: the calling thread
            out.applied.append(f"CPU affinity {list(cfg.cpu_affinity)}")
        except (OSError, AttributeError, ValueError) as exc:
            refused(f"CPU affinity {list(cfg.cpu_affinity)}", exc)
    if cfg.mlockall:
        try:
            with _memory_lock:
                _check(_libc().mlockall(MCL_CURRENT | MCL_FUTURE))
                _memory_lockers += 1
            out.locked_memory = True
            out.applied.append("mlockall")
        except (OSError, AttributeError) as exc:
            refused("mlockall", exc)
    out.policy = policy_in_force()
    out.affinity = tuple(sorted(os.sched_getaffinity(0)))
    out.previous_switch_interval = sys.getswitchinterval()
    sys.setswitchinterval(switch_interval)
    if cfg.gc_freeze:
        gc.freeze()
        out.frozen = True
        out.applied.append("gc frozen")
    return out


def restore(settings: ThreadSettings) -> None:
    """Undo the process-wide part (GIL switch interval, locked memory, frozen GC) when the cycle thread ends."""
    global _memory_lockers
    if settings.frozen:
        settings.frozen = False
        gc.unfreeze()
    if settings.previous_switch_interval is not None:
        sys.setswitchinterval(settings.previous_switch_interval)
    if settings.locked_memory:
        settings.locked_memory = False
        with _memory_lock:
            _memory_lockers -= 1
            if _memory_lockers == 0:            # the last cycle thread that locked it
                try:
                    _check(_libc().munlockall())
                except OSError as exc:
                    logger.warning("munlockall failed (%s)", exc)
