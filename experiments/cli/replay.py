"""``wmr-sim replay FILE.rrd [--web]``: open a recording in the rerun viewer."""
from __future__ import annotations

__all__ = ["add_parser", "cmd_replay"]


def cmd_replay(a) -> int:
    from wmr_sim.recording import replay
    return replay(a.file, web=a.web, port=a.port, web_viewer_port=a.web_viewer_port)


def add_parser(sub) -> None:
    s = sub.add_parser("replay", help="open a rerun recording (.rrd) in the viewer, or serve the web viewer "
                                      "on 127.0.0.1")
    s.add_argument("file", metavar="FILE.rrd")
    s.add_argument("--web", action="store_true", help="serve the web viewer (bound to 127.0.0.1 only)")
    s.add_argument("--port", type=int, default=9876, help="gRPC port of the web mode (default 9876)")
    s.add_argument("--web-viewer-port", type=int, default=9090, help="HTTP port of the web viewer (default 9090)")
    s.set_defaults(func=cmd_replay)
