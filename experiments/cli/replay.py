"""``wmr-sim replay FILE.rrd [FILE.rrd ...] [--web [--open]] [--merge OUT.rrd]``: open recordings in rerun."""
from __future__ import annotations

__all__ = ["add_parser", "cmd_replay"]


def cmd_replay(a) -> int:
    from wmr_sim.recording import replay
    return replay(a.file if len(a.file) > 1 else a.file[0], web=a.web, port=a.port,
                  web_viewer_port=a.web_viewer_port, open_browser=a.open, merge=a.merge)


def add_parser(sub) -> None:
    s = sub.add_parser("replay", help="open a rerun recording (.rrd) in the viewer, or serve it to the web viewer "
                                      "on 127.0.0.1",
                       description="Open a recording in the native rerun viewer, or (--web) serve it to rerun's "
                                   "web viewer and print the address that shows it; every server either way "
                                   "listens on 127.0.0.1 only. "
                                   "From another machine: ssh -N -L 9090:127.0.0.1:9090 -L 9876:127.0.0.1:9876 "
                                   "HOST, then open the printed address (docs/replay.md). Each recording is read "
                                   "to its end first: a truncated or damaged one is refused (exit 2).")
    s.add_argument("file", metavar="FILE.rrd", nargs="+",
                   help="one recording, or several runs of one manoeuvre: shown side by side in one scene")
    s.add_argument("--merge", metavar="OUT.rrd",
                   help="write the recordings combined side by side into OUT.rrd, open no viewer; OUT.rrd "
                        "must be none of the inputs (nor a symlink or hard link to one)")
    s.add_argument("--web", action="store_true",
                   help="serve the web viewer and the recording on 127.0.0.1 only; print the viewer's address")
    s.add_argument("--open", action="store_true", help="with --web: also open the address in the default browser")
    s.add_argument("--port", type=int, default=9876,
                   help="with --web: HTTP port that serves the recording file to the viewer (default 9876; "
                        "0: any free port)")
    s.add_argument("--web-viewer-port", type=int, default=9090,
                   help="with --web: HTTP port of the web viewer page (default 9090; 0: any free port)")
    s.set_defaults(func=cmd_replay)
