"""Benchmark of the VSM model library (issue 3): K evaluation, forward solve, inverse solve with a
stiffness target, every objective cold and warm (issue 14: inverse_<objective>_cold_* / _warm_*,
wall and thread CPU time, evaluations per solve; host_load_1min_objectives_start/_end), a whole
gait cycle; and the thesis's way (scipy least_squares over the unknowns with numeric Jacobians,
Alg. 2 / Alg. 5) on the same cases, with the ratio.

Run: python bench/runner.py model   (cwd = repo root, PYTHONPATH includes ros2_ws/src/vsm_control)
Times in microseconds (us) or milliseconds (ms); medians and p99 over many calls (bench/common.py).
The inverse solve is timed on the wall clock and the thread's CPU clock in the same calls:
inverse_descheduled_us_p99 (wall - CPU) and inverse_p99_calls_descheduled_share (of the calls at
the wall p99, the share of their time the shared host ran something else) attribute the wall p99;
host_load_1min and host_steal_share (hypervisor steal over that measurement) describe the host, and
ref_pow_ns / ref_loop_ns its current interpreter speed (figures scale with them).
"""
from __future__ import annotations

import itertools
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

_HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(_HERE))
_PKG = _HERE.parent / "ros2_ws" / "src" / "vsm_control"
if str(_PKG) not in sys.path:
    sys.path.insert(0, str(_PKG))

from common import time_calls  # noqa: E402

from vsm_control.model import gait, quasistatic, stiffness  # noqa: E402
from vsm_control.model.params import load_params  # noqa: E402

N_CASES = 40
REPEATS = 2000
THESIS_REPEATS = 20


def _reference_speed() -> dict:
    """Speed of this host right now (shared machine: figures scale with it): one float pow and one
    simple loop iteration of CPython [ns]."""
    import timeit

    pow_ns = min(timeit.repeat("a ** -1.4", setup="a = 0.013", number=200000, repeat=5)) / 200000 * 1e9
    loop_ns = min(timeit.repeat("for i in range(1000): x = x * 1.0001 + 1.0", setup="x = 0.0", number=200,
                                repeat=5)) / 200 / 1000 * 1e9
    return {"pow_ns": pow_ns, "loop_ns": loop_ns}


def _cases(params, rng):
    """Reachable (pose, load, pitch-stiffness target) cases inside the work range."""
    cases = []
    while len(cases) < N_CASES:
        pose = (rng.uniform(-0.4, 0.4), rng.uniform(-0.15, 0.15))
        load = (rng.uniform(-20.0, 20.0), rng.uniform(-5.0, 5.0))
        probe = quasistatic.solve_inverse(params, pose, load, "pitch_stiffness", pitch_stiffness=1e6)
        if "pitch_stiffness" not in probe.reachable_range:
            continue
        lo, hi = probe.reachable_range["pitch_stiffness"]
        target = lo + rng.uniform(0.1, 0.9) * (hi - lo)
        res = quasistatic.solve_inverse(params, pose, load, "pitch_stiffness", pitch_stiffness=target)
        if res.success:
            cases.append((pose, load, target, res))
    return cases


def cpu_time_calls(fn, repeats: int, warmup: int = 10) -> dict:
    """Like common.time_calls but on this thread's CPU time (CLOCK_THREAD_CPUTIME_ID): excludes
    the time the shared host deschedules us, which dominates wall-clock p99 here."""
    from common import percentile

    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeats):
        t0 = time.thread_time_ns()
        fn()
        samples.append((time.thread_time_ns() - t0) / 1e3)
    return {"median_us": statistics.median(samples), "p99_us": percentile(samples, 99)}


def wall_cpu_calls(fn, repeats: int, warmup: int = 10) -> dict:
    """Wall (perf_counter) and thread CPU time of the same calls, so the p99 can be attributed:
    descheduled = wall - CPU per call (time the shared host ran something else) [us]."""
    from common import percentile

    for _ in range(warmup):
        fn()
    wall, cpu = [], []
    for _ in range(repeats):
        c0 = time.thread_time_ns()
        w0 = time.perf_counter_ns()
        fn()
        w1 = time.perf_counter_ns()
        c1 = time.thread_time_ns()
        wall.append((w1 - w0) / 1e3)
        cpu.append((c1 - c0) / 1e3)
    gap = sorted(w - c for w, c in zip(wall, cpu))
    wall_p99 = percentile(wall, 99)
    slow = [i for i, w in enumerate(wall) if w >= wall_p99]
    return {"median_us": statistics.median(wall), "p99_us": wall_p99, "max_us": max(wall),
            "cpu_median_us": statistics.median(cpu), "cpu_p99_us": percentile(cpu, 99),
            "descheduled_p99_us": percentile(gap, 99),
            # of the calls at or above the wall p99: the median share of their wall time spent descheduled
            "p99_calls_descheduled_share": statistics.median(max(0.0, wall[i] - cpu[i]) / wall[i] for i in slow)}


def _host_state() -> dict:
    """1-min load average and the CPU jiffies so far (for the steal share over a run; Linux)."""
    out = {"load": os.getloadavg()[0]}
    try:
        with open("/proc/stat") as fh:
            vals = [int(v) for v in fh.readline().split()[1:]]
        out["total"], out["steal"] = sum(vals[:8]), vals[7]
    except (OSError, IndexError, ValueError):
        pass
    return out


def _cycler(items):
    it = itertools.cycle(items)
    return lambda: next(it)


def _objective_kwargs(objective: str, case) -> dict:
    """The targets of `objective` for a case: the case's pitch target, the roll stiffness its pitch
    solution has (reachable), the demo's 800 / 900 Nm/rad for the weighted fit, 50 N of preload."""
    _, _, target, res = case
    return {"pitch_stiffness": {"pitch_stiffness": target},
            "roll_stiffness": {"roll_stiffness": float(res.stiffness_matrix[1, 1])},
            "weighted_fit": {"pitch_stiffness": 800.0, "roll_stiffness": 900.0},
            "preload": {"preload": 50.0}}.get(objective, {})


def _objectives_cold_warm(params, cases) -> dict:
    """Every objective solved cold and warm (issue #14), wall and thread CPU time of the same calls:
    inverse_<objective>_cold_* from no warm start, inverse_<objective>_warm_* warm-started from the
    previous solution at a pose 2 mrad away in pitch (a control loop's step), report_range=False.
    Also the evaluations of the 1-D problem (InverseResult.iterations) per solve."""
    out = {}
    for objective in quasistatic.OBJECTIVES:
        args = [(c[0], c[1], _objective_kwargs(objective, c)) for c in cases]
        nxt = _cycler(args)

        def cold(objective=objective, nxt=nxt):
            pose, load, kw = nxt()
            return quasistatic.solve_inverse(params, pose, load, objective, **kw).actuator_lengths

        prev = [quasistatic.solve_inverse(params, pose, load, objective, **kw) for pose, load, kw in args]
        nxt_w = _cycler(list(zip(args, prev)))

        def warm(objective=objective, nxt_w=nxt_w):
            (pose, load, kw), last = nxt_w()
            return quasistatic.solve_inverse(params, (pose[0] + 2e-3, pose[1]), load, objective, warm_start=last,
                                             report_range=False, **kw).actuator_lengths

        for mode, fn in (("cold", cold), ("warm", warm)):
            t = wall_cpu_calls(fn, REPEATS // 2)
            key = f"inverse_{objective}_{mode}"
            out[f"{key}_us_median"], out[f"{key}_us_p99"] = t["median_us"], t["p99_us"]
            out[f"{key}_cpu_us_median"], out[f"{key}_cpu_us_p99"] = t["cpu_median_us"], t["cpu_p99_us"]
        warm_res = [quasistatic.solve_inverse(params, (pose[0] + 2e-3, pose[1]), load, objective, warm_start=last,
                                              report_range=False, **kw) for (pose, load, kw), last in zip(args, prev)]
        out[f"inverse_{objective}_cold_evaluations_median"] = float(statistics.median(r.iterations for r in prev))
        out[f"inverse_{objective}_warm_evaluations_median"] = float(statistics.median(r.iterations for r in warm_res))
    return out


def _global_objectives(params, cases) -> dict:
    """The objectives with several local minima (issue #14): the weighted fit's evaluation counts,
    the demo's stance (201 points, load scale 0.064, the controller's 90 % limits, cold); every
    objective cold and warm (_objectives_cold_warm); the earlier per-objective keys
    (inverse_min_force_us_*, inverse_preload_us_*, inverse_roll_stiffness_us_*) are their cold
    wall figures."""
    from dataclasses import replace

    out = {"host_load_1min_objectives_start": os.getloadavg()[0]}
    out.update(_objectives_cold_warm(params, cases))
    fit = _objective_kwargs("weighted_fit", cases[0])
    prev = [quasistatic.solve_inverse(params, c[0], c[1], "weighted_fit", **fit) for c in cases]
    out["inverse_weighted_fit_evaluations_median"] = float(statistics.median(r.iterations for r in prev))
    out["inverse_weighted_fit_evaluations_max"] = max(r.iterations for r in prev)
    for objective in ("min_force", "preload", "roll_stiffness"):
        for stat in ("median", "p99"):
            out[f"inverse_{objective}_us_{stat}"] = out[f"inverse_{objective}_cold_us_{stat}"]
    # the demo's stance
    lim = replace(params.limits, max_leg_force=0.9 * params.limits.max_leg_force,
                  max_chamber_pressure=0.9 * params.limits.max_chamber_pressure)
    profile = gait.load_stance_profile()
    _, pitch, torque = profile.sample(201)
    stance = [((b, 0.0), (t * profile.body_mass * 0.064, 0.0)) for b, t in zip(pitch, torque)]
    nxt_d = _cycler(stance)

    def demo():
        pose, load = nxt_d()
        return quasistatic.solve_inverse(params, pose, load, "weighted_fit", limits=lim, **fit).actuator_lengths

    t = time_calls(demo, REPEATS // 2)
    out["inverse_weighted_fit_demo_cold_us_median"] = t["median_us"]
    out["inverse_weighted_fit_demo_cold_us_p99"] = t["p99_us"]
    out["host_load_1min_objectives_end"] = os.getloadavg()[0]
    return out


def run() -> dict:
    params = load_params()
    rng = np.random.default_rng(20240611)
    cases = _cases(params, rng)
    ref = _reference_speed()
    out: dict = {"n_cases": len(cases), "ref_pow_ns_start": ref["pow_ns"], "ref_loop_ns_start": ref["loop_ns"]}

    # --- K evaluation (eq. 3.18) at solved configurations
    k_args = [(c[3].pose.tolist(), c[3].actuator_lengths.tolist()) for c in cases]
    nxt = _cycler(k_args)

    def k_eval():
        pose, qa = nxt()
        return stiffness.stiffness_matrix(params, pose, qa)

    t = time_calls(k_eval, REPEATS)
    out["k_eval_us_median"], out["k_eval_us_p99"] = t["median_us"], t["p99_us"]
    t = cpu_time_calls(k_eval, REPEATS)
    out["k_eval_cpu_us_median"], out["k_eval_cpu_us_p99"] = t["median_us"], t["p99_us"]

    # --- forward solve (Alg. 2) from a cold start (no x0) and warm-started
    f_args = [(c[3].actuator_lengths.tolist(), c[1], c[3].pose.tolist()) for c in cases]
    nxt_f = _cycler(f_args)

    def forward():
        qa, load, _ = nxt_f()
        res = quasistatic.solve_forward(params, qa, load)
        return res.pose

    t = time_calls(forward, REPEATS)
    out["forward_us_median"], out["forward_us_p99"] = t["median_us"], t["p99_us"]
    t = cpu_time_calls(forward, REPEATS)
    out["forward_cpu_us_median"], out["forward_cpu_us_p99"] = t["median_us"], t["p99_us"]
    nxt_fw = _cycler(f_args)

    def forward_warm():
        qa, load, pose = nxt_fw()
        pert = (pose[0] + 1e-3, pose[1] - 1e-3)
        return quasistatic.solve_forward(params, qa, load, x0=pert).pose

    t = time_calls(forward_warm, REPEATS)
    out["forward_warm_us_median"], out["forward_warm_us_p99"] = t["median_us"], t["p99_us"]

    # --- inverse solve with a pitch-stiffness target (default: reachable range reported too)
    i_args = [(c[0], c[1], c[2]) for c in cases]
    nxt_i = _cycler(i_args)

    def inverse():
        pose, load, target = nxt_i()
        res = quasistatic.solve_inverse(params, pose, load, "pitch_stiffness", pitch_stiffness=target)
        return res.actuator_lengths  # what a controller uses

    h0 = _host_state()
    t = wall_cpu_calls(inverse, REPEATS)
    h1 = _host_state()
    out["inverse_us_median"], out["inverse_us_p99"], out["inverse_us_max"] = t["median_us"], t["p99_us"], t["max_us"]
    out["inverse_cpu_us_median"], out["inverse_cpu_us_p99"] = t["cpu_median_us"], t["cpu_p99_us"]
    out["inverse_descheduled_us_p99"] = t["descheduled_p99_us"]
    out["inverse_p99_calls_descheduled_share"] = t["p99_calls_descheduled_share"]
    out["host_load_1min"] = h1["load"]
    if "total" in h0 and h1["total"] > h0["total"]:
        out["host_steal_share"] = (h1["steal"] - h0["steal"]) / (h1["total"] - h0["total"])
    nxt_n = _cycler(i_args)

    def inverse_norange():
        pose, load, target = nxt_n()
        res = quasistatic.solve_inverse(params, pose, load, "pitch_stiffness", pitch_stiffness=target,
                                        report_range=False)
        return res.actuator_lengths

    t = time_calls(inverse_norange, REPEATS)
    out["inverse_norange_us_median"], out["inverse_norange_us_p99"] = t["median_us"], t["p99_us"]
    nxt_r = _cycler(i_args)

    def inverse_with_range():
        # the reachable pitch and roll stiffness ranges are computed on first access
        pose, load, target = nxt_r()
        res = quasistatic.solve_inverse(params, pose, load, "pitch_stiffness", pitch_stiffness=target)
        return res.actuator_lengths, res.reachable_range

    t = time_calls(inverse_with_range, REPEATS // 2)
    out["inverse_with_ranges_us_median"], out["inverse_with_ranges_us_p99"] = t["median_us"], t["p99_us"]
    w_args = [(c[0], c[1], c[2], c[3]) for c in cases]
    nxt_w = _cycler(w_args)

    def inverse_warm():
        # control-loop style: warm start from the previous solution, slightly moved target
        pose, load, target, prev = nxt_w()
        res = quasistatic.solve_inverse(params, (pose[0] + 2e-3, pose[1]), load, "pitch_stiffness",
                                        pitch_stiffness=target * 1.01, warm_start=prev, report_range=False)
        return res.actuator_lengths

    t = time_calls(inverse_warm, REPEATS)
    out["inverse_warm_us_median"], out["inverse_warm_us_p99"] = t["median_us"], t["p99_us"]
    nxt_e = _cycler(i_args)

    def inverse_energy():
        pose, load, _ = nxt_e()
        return quasistatic.solve_inverse(params, pose, load, "min_energy").actuator_lengths

    t = time_calls(inverse_energy, REPEATS // 2)
    out["inverse_min_energy_us_median"], out["inverse_min_energy_us_p99"] = t["median_us"], t["p99_us"]
    iters = [quasistatic.solve_inverse(params, *a[:2], "pitch_stiffness", pitch_stiffness=a[2]).iterations
             for a in i_args]
    out["inverse_evaluations_median"] = float(statistics.median(iters))
    out.update(_global_objectives(params, cases))

    # --- whole gait cycle (thesis 4.6): 51 stance points, warm-started, weighted fit 800/900 Nm/rad
    profile = gait.load_stance_profile()
    p_gait = gait.study_params(params, profile)
    cfg = profile.study["modes"]["predefined_stiffness"]
    cfg_e = profile.study["modes"]["energy_optimal"]
    samples = []
    for _ in range(7):
        t0 = time.perf_counter()
        gait.solve_stance(p_gait, profile, "predefined_stiffness", cfg, back_compute=False)
        samples.append((time.perf_counter() - t0) * 1e3)
    out["gait_cycle_ms"] = statistics.median(samples)
    samples = []
    for _ in range(7):
        t0 = time.perf_counter()
        gait.solve_stance(p_gait, profile, "energy_optimal", cfg_e, back_compute=False)
        samples.append((time.perf_counter() - t0) * 1e3)
    out["gait_cycle_energy_ms"] = statistics.median(samples)
    out["gait_points"] = int(profile.study.get("n_points", 51))

    # --- the thesis's way on the same cases
    th_cases = cases[:10]
    nxt_t = _cycler(th_cases)
    results = []

    def thesis_inverse():
        pose, load, target, ours = nxt_t()
        r = quasistatic.thesis_inverse_stiffness(params, pose, target, float(ours.stiffness_matrix[1, 1]))
        results.append((r, pose, load, target))
        return r

    t = time_calls(thesis_inverse, THESIS_REPEATS, warmup=2)
    out["thesis_inverse_us_median"], out["thesis_inverse_us_p99"] = t["median_us"], t["p99_us"]
    out["speedup_vs_thesis"] = out["thesis_inverse_us_median"] / out["inverse_us_median"]
    out["speedup_vs_thesis_norange"] = out["thesis_inverse_us_median"] / out["inverse_norange_us_median"]
    # quality of the thesis-style answers: equilibrium under the requested load (Alg. 5 drops it)
    eq_res, k_err = [], []
    for r, pose, load, target in results[:10]:
        qa = r.x[:3]
        try:
            k = stiffness.stiffness(params, pose, qa)
        except ValueError:
            continue
        eq_res.append(float(np.linalg.norm(k.torque - np.array(load))))
        k_err.append(abs(k.matrix[0, 0] - target) / target)
    out["thesis_inverse_equilibrium_residual_Nm_median"] = statistics.median(eq_res) if eq_res else float("nan")
    out["thesis_inverse_pitch_rel_error_median"] = statistics.median(k_err) if k_err else float("nan")
    nxt_tf = _cycler(f_args[:10])

    def thesis_forward():
        qa, load, _ = nxt_tf()
        return quasistatic.thesis_forward(params, qa, load)

    t = time_calls(thesis_forward, THESIS_REPEATS, warmup=2)
    out["thesis_forward_us_median"], out["thesis_forward_us_p99"] = t["median_us"], t["p99_us"]
    out["forward_speedup_vs_thesis"] = out["thesis_forward_us_median"] / out["forward_us_median"]
    ref = _reference_speed()
    out["ref_pow_ns_end"], out["ref_loop_ns_end"] = ref["pow_ns"], ref["loop_ns"]
    return out


if __name__ == "__main__":
    for key, value in run().items():
        print(f"model.{key:45s} {value:.4g}" if isinstance(value, float) else f"model.{key:45s} {value}")
