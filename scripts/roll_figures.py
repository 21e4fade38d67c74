#!/usr/bin/env python3
"""Figures of issue 16 (options.waist_roll: unload_hip, DESIGN 1.4a and 3) for hoap1,
OP3 and TALOS: each robot's default-style request planned at fixed attitude and with
unload_hip; prints one JSON object per robot.

Usage: GAITPLAN=target/debug/gaitplan [ROLL_LIMIT=deg] [EXTRA_OPTIONS='{"baseline_knee_bend_deg": 30}']
       scripts/roll_figures.py [ROBOT ...]
(robots: hoap1 op3 talos; the OP3 and TALOS uploads and gaits of scripts/digest.sh)."""
import json, os, subprocess, sys, tempfile

BIN = os.environ.get("GAITPLAN", "target/release/gaitplan")
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def robot_args(name, work):
    if name == "hoap1":
        return [], {}
    if name == "op3":
        urdf = open(os.path.join(ROOT, "robots/robotis_op3.urdf")).read()
        body = {"name": "robotis_op3", "urdf": urdf,
                "foot": {"sole_depth": 0.0305, "length": 0.114, "width": 0.053, "center_offset_x": -0.0001}}
        gait = {"steps": 6, "step_length": 0.2 * 0.22015, "step_width": 0.07, "swing_height": 0.06 * 0.22015}
    else:
        urdf = open(os.path.join(ROOT, "robots/talos_reduced.urdf")).read()
        body = {"name": "talos_reduced", "urdf": urdf, "foot": {"length": 0.20, "width": 0.10}}
        gait = {"steps": 6}
    path = os.path.join(work, name + ".json")
    json.dump(body, open(path, "w"))
    return ["--robot-urdf", path], {"gait": gait}


def plan(name, work, options):
    args, req = robot_args(name, work)
    req = dict(req)
    req["options"] = options
    rpath = os.path.join(work, f"{name}_req.json")
    json.dump(req, open(rpath, "w"))
    tpath = os.path.join(work, f"{name}_traj.json")
    out = subprocess.run([BIN, "plan", "--request", rpath, "--trajectory", tpath, *args],
                         capture_output=True, text=True)
    if out.returncode != 0:
        return {"error": out.stderr.strip()[-2000:]}, None
    return json.loads(out.stdout), json.load(open(tpath))


def mid_ss_torque(traj, joint_of):
    """Mean |tau| of the stance hip roll at the middle sample of every single support."""
    s = traj["samples"]
    runs, start = [], None
    for i, x in enumerate(s):
        if x["support"] == "double":
            if start is not None:
                runs.append((start, i))
                start = None
        elif start is None:
            start = i
    vals = []
    for a, b in runs:
        m = (a + b) // 2
        side = s[m]["support"]
        vals.append(abs(s[m]["tau"][joint_of[side]]))
    return sum(vals) / len(vals) if vals else None


def hip_energy(metrics, names):
    j = metrics.get("joint_energy_per_cycle_j") or {}
    return sum(j.get(n, 0.0) for n in names)


def main():
    robots = sys.argv[1:] or ["hoap1", "op3", "talos"]
    # robot -> {left, right}; TALOS numbers its leg joints (hip yaw, roll, pitch, knee, ...)
    hip_names = {"talos": {"left": "leg_left_2_joint", "right": "leg_right_2_joint"}}
    hip_names.update(json.loads(os.environ.get("HIP_ROLL_JOINTS", "{}")))
    work = tempfile.mkdtemp()
    for name in robots:
        extra = json.loads(os.environ.get("EXTRA_OPTIONS", "{}"))
        fixed_m, fixed_t = plan(name, work, dict(extra))
        roll_opts = {**extra, "waist_roll": "unload_hip"}
        if os.environ.get("ROLL_LIMIT"):
            roll_opts["waist_roll_limit_deg"] = float(os.environ["ROLL_LIMIT"])
        roll_m, roll_t = plan(name, work, roll_opts)
        res = {"robot": name}
        if fixed_t is None or roll_t is None:
            res["fixed_error"] = fixed_m.get("error")
            res["roll_error"] = roll_m.get("error")
            print(json.dumps(res))
            continue
        names = fixed_t["joints"]
        joint_of = hip_names.get(name)
        if joint_of is None:
            # find each side's hip roll joint by name
            def pick(side):
                c = [i for i, n in enumerate(names) if "hip" in n.lower() and "roll" in n.lower()
                     and (n.lower().startswith(side[0]) or ("_" + side[0] + "_") in n.lower() or side in n.lower())]
                if not c:
                    c = [i for i, n in enumerate(names) if n.lower() in (side[0] + "_hip_r", side[0] + "_hip_roll")]
                return c[0]
            joint_of = {"left": pick("left"), "right": pick("right")}
        else:
            joint_of = {k: names.index(v) for k, v in joint_of.items()}
        hip = [names[joint_of["left"]], names[joint_of["right"]]]
        fb, rb = fixed_m["baseline"], roll_m["baseline"]
        tf, tr = mid_ss_torque(fixed_t, joint_of), mid_ss_torque(roll_t, joint_of)
        e = lambda m: m.get("energy_per_cycle_j")
        pct = lambda ref, x: None if not ref or x is None else round(100 * (1 - x / ref), 2)
        res.update({
            "hip_roll_joints": hip,
            "stance_hip_roll_torque_mid_ss_nm": {"fixed": tf, "unload_hip": tr, "ratio": tr / tf if tf else None},
            "baseline_hip_roll_energy_j": {"fixed": hip_energy(fb, hip), "unload_hip": hip_energy(rb, hip),
                                             "saving_pct": pct(hip_energy(fb, hip), hip_energy(rb, hip))},
            "energy_per_cycle_j": {"fixed_baseline": e(fb), "fixed_plan": e(fixed_m), "roll_baseline": e(rb), "roll_plan": e(roll_m)},
            "straight_leg_total_vs_fixed_baseline_pct": pct(e(fb), e(roll_m)),
            "knee_saving_fixed_pct": pct(e(fb), e(fixed_m)),
            "knee_saving_roll_pct": pct(e(rb), e(roll_m)),
            "waist_roll_max_deg": roll_m["waist_roll_max_deg"],
            "swing_path": roll_m["swing_path"],
            "spells": {"fixed": fixed_m["knee_straight_spells_per_cycle"], "unload_hip": roll_m["knee_straight_spells_per_cycle"]},
            "iterations": {"fixed": [fixed_m["iterations"], fixed_m["iterations_run"], fb["iterations"]],
                           "unload_hip": [roll_m["iterations"], roll_m["iterations_run"], rb["iterations"]]},
            "height_search": {"fixed": fixed_m["height_search"], "unload_hip": roll_m["height_search"]},
            "zmp": {k: [m["zmp_error_rms_m"], m["zmp_error_max_m"], m["zmp_margin_min_m"]]
                    for k, m in (("fixed", fixed_m), ("unload_hip", roll_m), ("roll_baseline", rb))},
            "drive_ratios": {k: [m["motor_peak_torque_ratio"], m["motor_rms_torque_ratio"], m["motor_voltage_ratio"], m["torque_limit_ratio_max"]]
                             for k, m in (("fixed", fixed_m), ("unload_hip", roll_m), ("fixed_baseline", fb), ("roll_baseline", rb))},
        })
        print(json.dumps(res))


if __name__ == "__main__":
    main()
