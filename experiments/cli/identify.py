"""``wmr-sim identify``: K / (tau s + 1) from 1 V steps on the MuJoCo robot (Figs. 5-6)."""
from __future__ import annotations

from .common import print_json

__all__ = ["add_parser", "cmd_identify"]


def cmd_identify(a) -> int:
    from wmr_sim.identify import identify
    from wmr_sim.run import RunDef, build_plant, split_pairs
    keys = {"plant.kind": "mujoco", **({"plant.timestep": a.timestep} if a.timestep is not None else {})}
    rd = RunDef.from_keys(keys, where="identify")
    if a.set:
        rd = rd.with_keys(split_pairs(a.set, "--set"), text=True)
    if a.save:
        from wmr_sim.store import check_writable
        check_writable(a.save)
    plant = build_plant(rd)
    r = identify(plant, hold=a.hold)
    d = r.full_dict()
    if a.save:
        import hashlib
        from pathlib import Path

        from wmr_sim.model import SCENE_XML
        from wmr_sim.store import write_json
        mjcf = Path(rd.get("plant.mjcf") or SCENE_XML)
        sha = hashlib.sha256(mjcf.read_bytes()).hexdigest() if mjcf.is_file() else None
        from wmr_sim.identify import saved_model
        write_json(a.save, saved_model(r, dict(rd.config), sha))
    if a.json:
        print_json(d)
        return 0
    what = "MuJoCo robot" if plant.name == "mujoco" else f"{plant.name} plant"
    print(f"Identification on the {what} (1 V steps 0-12 V, 50 Hz, timestep {r.timestep * 1e3:g} ms)")
    print(f"{'wheel':6} {'step [V]':>10} {'dU eff [V]':>10} {'K [rad/s/V]':>12} {'tau [s]':>9}")
    for s in d["per_step"]:
        print(f"{s['wheel']:6} {s['u_from_v']:4.0f}->{s['u_to_v']:<4.0f} {s['du_effective_v']:10.2f} "
              f"{s['K']:12.4f} {s['tau']:9.4f}")
    kc, tc = d["K_ci95"], d["tau_ci95"]
    print(f"mean K   = {r.K:.4f} rad/s/V  (paper 1.715; {d['K_error_pct']:+.2f} %)  95 % CI [{kc[0]:.4f}, {kc[1]:.4f}]")
    print(f"mean tau = {r.tau:.4f} s      (paper 0.09;  {d['tau_error_pct']:+.2f} %)  95 % CI [{tc[0]:.4f}, {tc[1]:.4f}]")
    for side, f in d["arx"].items():
        print(f"ARX fit of the CARIMA model ({side} wheel): K = {f['K']:.4f} rad/s/V, tau = {f['tau']:.4f} s")
    print(f"wheel slip over the run (true wheel vs odometer): {r.slip_pct:.3f} %")
    if a.save:
        print(f"saved: {a.save} (use it with --set design.model={a.save})")
    return 0


def add_parser(sub) -> None:
    s = sub.add_parser("identify", help="identify K / (tau s + 1) from 1 V steps on the MuJoCo robot (Figs. 5-6)")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.add_argument("--timestep", type=float, default=None, help="physics timestep [s] (default 0.001)")
    s.add_argument("--hold", type=float, default=1.0, help="duration of each voltage level [s]")
    s.add_argument("--save", metavar="model.json", help="write K, tau, their intervals, the steps, the robot's run "
                                                        "keys and the MJCF's hash: a design.model for runs")
    s.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="robot run keys (model.*, motor.*, friction.*, odometer.*, plant.*): identify a variant "
                        "(plant.kind=linear identifies G(s) itself: a check of the fit)")
    s.set_defaults(func=cmd_identify)
