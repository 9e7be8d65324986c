"""What a benchmark run shows: the table of every row against the baseline and the floor,
the verdicts and the micro table (``print_report``), and the figure (``make_figure``:
lockstep steps/s as bars, the real-time round trip as p50/p99/max)."""
from __future__ import annotations

from pathlib import Path
from typing import Any

from .results import TARGETS, fmt

#: the table's row labels, in the table's order
LABELS = {"baseline": "baseline (3 proc, SingleThreaded spin_once)",
          "floor_mp": "floor: bare ping-pong, 3 processes",
          "floor_sp": "floor: bare ping-pong, 1 process",
          "lockstep_mp_norec": "lockstep, 4 processes, no recorder",
          "lockstep_mp_rec": "lockstep, 5 processes, recorder",
          "lockstep_sp_norec": "lockstep, --single-process, no recorder",
          "lockstep_sp_rec": "lockstep, --single-process, recorder",
          "lockstep_mp_rec_clock1": "  the same, 5 proc, /clock every step",
          "lockstep_sp_rec_clock1": "  the same, 1 proc, /clock every step",
          "lockstep_mp_rec_batch1": "  the same, 5 proc, state/status every step",
          "lockstep_sp_rec_batch1": "  the same, 1 proc, state/status every step",
          "lockstep_mp_rec_fifo": "  the same, 5 proc, SCHED_FIFO 50",
          "realtime_500": "real time 500 Hz, 5 proc + recorder",
          "realtime_800": "real time 800 Hz, 5 proc + recorder",
          "realtime_1000": "real time 1 kHz, 5 proc + recorder",
          "realtime_800_fifo": "real time 800 Hz, SCHED_FIFO 50",
          "realtime_1000_fifo": "real time 1 kHz, SCHED_FIFO 50",
          "simulate_2dof": "numeric loop (no DDS), 2-DOF",
          "simulate_4x8": "numeric loop (no DDS), 4 cars x 8 magnets",
          "simulate_2dof_nobag": "numeric 2-DOF 20 s, in memory",
          "simulate_2dof_bag_per_message": "  + bag per message (before), batched",
          "simulate_2dof_bag_batched": "  + bag in bulk, batched",
          "simulate_2dof_bag_per_step": "  + bag in bulk, per-step topics",
          "lockstep_mp_rec_batched": "lockstep, 5 proc + rec, bag batched",
          "lockstep_mp_rec_per_step": "lockstep, 5 proc + rec, bag per step",
          "flex_2dof": "numeric, flexible: 2-DOF, single spans",
          "flex_4x8": "numeric, flexible: 4x8, two-span beams",
          "flex_graph_2dof": "graph (4 proc + rec), flexible 2-DOF",
          "lockstep_mp_rec_foxglove": "lockstep, 5 proc + rec + foxglove bridge",
          "lockstep_mp_rec_foxglove_client": "  the same, a client reading every topic",
          "realtime_500_foxglove_client": "real time 500 Hz, + rec, bridge, client",
          "realtime_1000_foxglove_client": "real time 1 kHz, + rec, bridge, client"}


def print_report(res: dict[str, Any]) -> None:
    """The table (medians; each graph row over the baseline and the floor of its kind), the
    verdicts and the micro table, on stdout."""
    m = res["measurements"]
    print(f"\nmachine: {res['machine']['cpu_count']} CPUs, load average {res['machine']['loadavg_start']} -> "
          f"{res['machine']['loadavg_end']}; {res['config']['repeat']} repeat(s), medians")
    print(f"\n{'loop':<40}{'steps/s':>10}{'x base':>8}{'x floor':>9}{'rt p50 ms':>11}{'rt p99 ms':>11}{'rt max ms':>11}"
          f"{'missed %':>10}{'late %':>8}")
    base = m.get("baseline", {}).get("steps_per_second")
    floor_mp = m.get("floor_mp", {}).get("steps_per_second")
    floor_sp = m.get("floor_sp", {}).get("steps_per_second")
    for key, label in LABELS.items():
        a = m.get(key)
        if not a or "steps_per_second" not in a:
            if a:
                print(f"{label:<40}  FAILED: {a['runs'][0].get('error', '?')[:80]}")
            continue
        sps, rt = a["steps_per_second"], a["round_trip_s"]
        ratio = f"{sps / base:.2f}" if base and sps and key.startswith(("baseline", "lockstep", "flex_graph")) else "-"
        floor = floor_sp if ("_sp" in key) else floor_mp if key.startswith(("baseline", "lockstep", "flex_graph")) else None
        to_floor = f"{sps / floor:.2f}" if floor and sps else "-"
        print(f"{label:<40}{fmt(sps):>10}{ratio:>8}{to_floor:>9}{fmt(rt.get('worst_p50'), 1e3, 3):>11}"
              f"{fmt(rt.get('worst_p99'), 1e3, 3):>11}{fmt(rt.get('worst_max'), 1e3, 2):>11}"
              f"{fmt(a.get('deadline_miss_fraction'), 100, 2):>10}{fmt(a.get('late_command_fraction'), 100, 2):>8}")
    print("(round trip: lockstep/realtime = sensor publish -> command arrival, later of the two controllers; "
          "baseline = publish -> both answers)")
    print("\ntargets:")
    for v in res["verdicts"]:
        print(f"  [{'MET' if v['met'] else 'NOT MET'}] {v['target']}: {v['measured']}")
    if res.get("micro"):
        mc = res["micro"]
        print("\nper-step costs in one process, us per call (what one lockstep step is made of):")
        for k, v in mc.items():
            print(f"  {k:<44}{v:>9.1f}")


def write_markdown(res: dict[str, Any], path: Path) -> None:
    """The table (every row: median steps/s, each repeat, CPU steps/s of the numeric rows,
    the row over the floor of its kind) and the verdicts as Markdown, into ``path``."""
    m = res["measurements"]
    floors = {"mp": m.get("floor_mp", {}).get("steps_per_second"), "sp": m.get("floor_sp", {}).get("steps_per_second")}
    lines = [f"# bench_loop {res['created']}", "",
             f"{res['machine']['cpu_count']} CPUs, load average {res['machine']['loadavg_start']} -> "
             f"{res['machine']['loadavg_end']}; {res['config']['repeat']} repeat(s), interleaved, medians; "
             f"{res['config']['steps']} lockstep steps per graph row", "",
             "| loop | steps/s | repeats | CPU steps/s | x floor |", "|---|---|---|---|---|"]
    for key, label in LABELS.items():
        a = m.get(key)
        if not a or "steps_per_second" not in a:
            continue
        kind = "sp" if "_sp" in key or key.startswith("simulate") else \
            "mp" if key.startswith(("baseline", "lockstep", "flex_graph")) else None
        floor = floors.get(kind) if kind else None
        reps = ", ".join(fmt(v) for v in a.get("steps_per_second_all", []))
        to_floor = f"{a['steps_per_second'] / floor:.2f}" if floor else "-"
        lines.append(f"| {label.strip()} | {fmt(a['steps_per_second'])} | {reps} | "
                     f"{fmt(a.get('cpu_steps_per_second'))} | {to_floor} |")
    lines += ["", "Numeric rows: steps/s of the loop (its set-up excluded, closing the bag included); CPU steps/s "
              "over the whole call (set-up included); x floor: over the floor of its kind (the numeric rows: the "
              "one-process floor).", "", "## Targets", ""]
    lines += [f"- **{'met' if v['met'] else 'not met'}**: {v['target']}: {v['measured']}" for v in res["verdicts"]]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def make_figure(res: dict[str, Any], path: Path) -> None:
    """Lockstep steps/s as bars with the floors and the targets (left), the real-time round
    trip p50 / p99 / max with the missed deadlines (right), into ``path`` (PNG)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    m = res["measurements"]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.5))
    keys = ["baseline", "lockstep_mp_norec", "lockstep_mp_rec", "lockstep_sp_norec", "lockstep_sp_rec"]
    names = ["baseline\n3 proc", "project\n4 proc", "project\n+recorder", "single\nprocess", "single\n+recorder"]
    vals = [m.get(k, {}).get("steps_per_second") or 0 for k in keys]
    ax1.bar(names, vals, color=["0.6", "C0", "C0", "C1", "C1"])
    base = m.get("baseline", {}).get("steps_per_second")
    if base:
        ax1.axhline(2 * base, color="C0", ls="--", lw=1, label="target 4 proc: 2x baseline")
    for key, color, label in (("floor_mp", "C0", "floor, 3 processes (bare ping-pong)"),
                              ("floor_sp", "C1", "floor, 1 process")):
        floor = m.get(key, {}).get("steps_per_second")
        if floor:
            ax1.axhline(floor, color=color, ls=":", lw=1.5, label=f"{label}: {floor:,.0f}/s")
    ax1.axhline(TARGETS["sp_steps_per_second"], color="C1", ls="--", lw=1,
                label=f"target single: {TARGETS['sp_steps_per_second']:,.0f}/s")
    ax1.set_yscale("log")
    ax1.set_ylabel("lockstep steps / s (median)")
    ax1.legend(fontsize=8)
    for i, v in enumerate(vals):
        ax1.text(i, v, f"{v:,.0f}", ha="center", va="bottom", fontsize=8)
    rts = [(k, n) for k, n in (("realtime_500", "500 Hz"), ("realtime_800", "800 Hz"), ("realtime_1000", "1 kHz"),
                               ("realtime_1000_fifo", "1 kHz\nFIFO")) if k in m]
    width = 0.25
    for j, stat in enumerate(("worst_p50", "worst_p99", "worst_max")):
        ys = [(m.get(k, {}).get("round_trip_s", {}).get(stat) or 0) * 1e3 for k, _ in rts]
        ax2.bar([i + (j - 1) * width for i in range(len(rts))], ys, width, label=stat.replace("worst_", ""))
    ax2.axhline(1.0, color="r", ls="--", lw=1, label="target p99 < 1 ms (1 kHz)")
    ax2.set_xticks(range(len(rts)))
    ax2.set_xticklabels([f"{n}\nmissed {fmt(m.get(k, {}).get('deadline_miss_fraction'), 100, 2)} %"
                         for k, n in rts])
    ax2.set_yscale("log")
    ax2.set_ylabel("round trip sensor -> command [ms]")
    ax2.legend(fontsize=8)
    fig.suptitle(f"bench_loop: {res['machine']['cpu_count']} CPUs, load {res['machine']['loadavg_start']}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
