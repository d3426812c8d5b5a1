"""auv-sil's summary text: the run's line, the failsafe, logging, bottom and parameter-change
lines (printed even with ``--quiet``), then the details (:func:`print_summary`)."""

from __future__ import annotations

import math

from ..summary_text import bottom_text, lateral_text, settle_text

__all__ = ["print_summary", "logging_line", "param_changes_text"]


def logging_line(summ: dict) -> str | None:
    """``logging: the autopilot's disk was full: log.csv stopped after 74 of 400 rows (File too
    large (EFBIG)), ...; the plant flew 400 steps`` or None when nothing was dropped."""
    lg = summ.get("logging") or {}
    parts = []
    for name, d in sorted((lg.get("autopilot") or {}).items()):
        unit = next((k[8:] for k in d if k.startswith("written_")), "records")
        parts.append(f"{name} stopped after {d.get('written_' + unit)} {unit}, "
                     f"{d.get('dropped_' + unit)} dropped ({d.get('error')})")
    if not lg.get("autopilot_summary_written", True):
        parts.append("its summary.json could not be written (see autopilot.log)")
    if not parts:
        return None
    return (f"logging: the autopilot's disk was full: {'; '.join(parts)}; the autopilot made "
            f"{lg.get('autopilot_rows_flown', '?')} rows, the plant flew "
            f"{lg.get('plant_steps', '?')} steps")


def param_changes_text(summ: dict, show: int = 8) -> str:
    """``parameter changes: 1 accepted, 6 refused: FS_PITCH_DEG 45 -> 30 at 0.000 s from
    127.0.0.1:40000 sys 255 comp 190; ...`` (the first ``show`` of them), or "" when the run had
    none (or its autopilot does not record them)."""
    tot = summ.get("param_changes_total")
    if not tot or not (tot.get("accepted") or tot.get("refused")):
        return ""
    items = []
    for c in summ.get("param_changes", [])[:show]:
        verdict = "" if c.get("accepted") else " REFUSED"
        new = c.get("new")
        new = f"{new:g}" if isinstance(new, (int, float)) else str(new)
        items.append(f"{c.get('name')} {c.get('old', math.nan):g} -> {new}{verdict} at "
                     f"{c.get('t', math.nan):.3f} s from {c.get('source')}")
    more = len(summ.get("param_changes", [])) - show
    tail = f"; ... {more} more in summary.json" if more > 0 else ""
    return (f"parameter changes: {tot.get('accepted', 0)} accepted, {tot.get('refused', 0)} "
            f"refused: " + "; ".join(items) + tail)


def print_summary(a, sc, summ: dict, files, info) -> None:
    settle = settle_text(summ)
    bad = summ["bad_input"]
    il = "PIL" if info.get("autopilot") == "pil" else "SIL"
    if summ.get("steps"):
        line = (
            f"{sc.controller} {il} ({info['clock']}): {summ['steps']} steps at "
            f"{summ['rate_hz']:g} Hz in {info['wall_s']:.2f} s wall (x{info.get('rtf') or 0:.1f} "
            f"real time), settle {settle}, max |delta_c| {summ['max_abs_delta_c_deg']:.4g} deg, "
            f"IAE(z_e) {summ['iae_z_e']:.3f} m s, final z_e {summ['final_z_e']:.2e} m, bad input "
            f"{bad['total']} -> {a.out}"
        )
    else:
        line = (f"{sc.controller} {il} ({info['clock']}): 0 steps in {info['wall_s']:.2f} s wall, "
                f"bad input {bad['total']} -> {a.out}")
    print(line)
    print(summ["failsafe_summary"])  # even with --quiet: the run's failsafe events, or none
    if summ.get("model") == "6dof" and summ.get("steps"):
        print(lateral_text(summ))  # even with --quiet: the horizontal plane's line of a 3-D run
    ll = logging_line(summ)
    if ll:
        print(ll)  # even with --quiet: the run's log is not whole
    bt = bottom_text(summ)
    if bt:
        print(bt)  # even with --quiet: collisions are the run's outcome
    pt = param_changes_text(summ)
    if pt:
        print(pt)  # even with --quiet: a parameter changed in flight is the run's story too
    if a.quiet:
        return
    rr = summ.get("range_readings")
    if rr is not None:
        ar = rr.get("autopilot") or {}
        refused = {k: v for k, v in ar.items() if v and k not in ("received", "used",
                                                                    "superseded")}
        print(f"  range readings: {rr.get('sent_by_plant')} DISTANCE_SENSOR sent by the plant, "
              f"{ar.get('received', 0)} received and {ar.get('used', 0)} used by the autopilot, "
              f"refused or dropped {refused or 'none'}")
    fw = summ.get("firmware")
    if fw is not None:
        c = fw.get("counters", {})
        mean = fw.get("step_ticks_mean")
        print(f"  firmware (QEMU mps2-an386): {c.get('RX_SAMPLE', 0)} samples stepped, "
              f"repeats {c.get('RX_REPEAT', 0)}, watchdog trips {c.get('WDG_TRIPS', 0)}, "
              f"stack high-water {fw.get('stack_max_bytes')} B, auv_step "
              f"{'?' if mean is None else f'{mean:.0f}'} SysTick ticks mean, max "
              f"{fw.get('step_ticks_max')} (QEMU on host time: not the target's; its "
              "instructions: tools/bench_pil.py)")
    rt = summ.get("runtime", {})
    fs = summ.get("failsafe", {})
    print(f"  autopilot: {rt.get('exit_reason', '?')}; sensor-loss failsafes "
          f"{rt.get('failsafe_events', 0)}, supervisor events {len(fs.get('events', []))}"
          f"{' ' + str(fs['events'][:3]) if fs.get('events') else ''}, armed at end "
          f"{rt.get('armed_at_end')}")
    fm = summ.get("fin") or {}
    if fm.get("cmd_reversals_per_s") is not None:
        print(f"  fin after the approach (from {fm['from_s']:.2f} s): "
              f"{fm['cmd_reversals_per_s']:.1f} command reversals/s, command travel "
              f"{fm['cmd_travel_deg_s']:.0f} deg/s, fin travel {fm['fin_travel_deg_s']:.0f} "
              f"deg/s, peak fin rate {fm['peak_fin_rate_deg_s']:.0f} deg/s, at the limit "
              f"{100 * fm['cmd_at_limit_share']:.0f} % of the time")
    if "servo" in summ:
        sv = summ["servo"]["autopilot_link"]
        print(f"  CAN servo: {sv.get('sent', 0)} commands sent, {sv.get('rx_ok', 0)} frames "
              f"accepted, {sum(v for k, v in sv.items() if k.startswith('rx_') and k not in ('rx_ok', 'rx_lost'))}"
              " refused; logs autopilot/can.log, servo/can.log")
    for port, counts in (("autopilot plant port", bad["autopilot_plant_port"]),
                         ("autopilot GCS port", bad["autopilot_gcs_port"]),
                         ("plant port", bad["plant_port"])):
        nz = {k: v for k, v in counts.items() if v}
        print(f"  bad input on {port}: {nz or 'none'}")
    tm = summ.get("timing_us_per_step", {})
    if tm.get("plant"):
        print("  per step [us]: plant " + ", ".join(f"{k} {v:.1f}" for k, v in tm["plant"].items())
              + "; autopilot " + ", ".join(f"{k} {v:.1f}" for k, v in tm["autopilot"].items()))
    if "realtime" in summ:
        r = summ["realtime"]
        print(f"  real-time loop: {r['ticks']} ticks, overruns {r['overruns']}, wake lateness "
              f"p50/p99/max {r['wake_lateness_us'].get('p50', 0):.0f}/"
              f"{r['wake_lateness_us'].get('p99', 0):.0f}/{r['wake_lateness_us'].get('max', 0):.0f}"
              " us")
    if files:
        print("  plots: " + ", ".join(f.name for f in files))
