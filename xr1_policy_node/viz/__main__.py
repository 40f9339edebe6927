"""`python -m xr1_policy_node.viz`: what the policy sees and plans, in a browser, offline.

  --bag DIR     a recorded bag (ours, or any rosbag2 MCAP with the stack's topics); a bag
                without the plan topics opens with what it has
  --live        the ROS graph: subscribes (only) to one robot's topics in any namespace
                (--namespace, else the first one a message of the stack arrives in); an empty
                graph shows an empty viewer that fills when data arrives

Serves rerun's web viewer, bundled in the rerun-sdk wheel (no internet), on --port and prints
the URL to open; the data goes to the page from a gRPC server on --grpc-port. Both listen on
every interface (rerun's choice). --save FILE.rrd writes a recording instead (open it with
`rerun FILE.rrd` or drop it on a viewer). A port in use is a one-line error naming it.
"""

from __future__ import annotations

import argparse
import errno
import signal
import socket
import sys
import time
from urllib.parse import quote

DEFAULT_PORT = 9090
DEFAULT_GRPC_PORT = 9876


def viewer_url(port: int, grpc_uri: str) -> str:
    """The page to open: the bundled web viewer, told where its data comes from."""
    return f"http://localhost:{port}/?url={quote(grpc_uri, safe='')}"


def check_port(port: int, what: str) -> str:
    """'' when `port` can be listened on, else the one line that says why not."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        # As servers bind: connections of a server that just stopped (TIME_WAIT) do not count,
        # a socket listening there does.
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("0.0.0.0", port))
        except OSError as e:
            why = "in use" if e.errno == errno.EADDRINUSE else e.strerror
            return f"viz: port {port} ({what}) is {why}: pick another with {what}"
    return ""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m xr1_policy_node.viz", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--bag", metavar="DIR", help="a recorded bag directory (or .mcap file)")
    src.add_argument("--live", action="store_true", help="subscribe to the ROS graph")
    ap.add_argument("--namespace", help="the robot's namespace (default: the first one a message arrives in)")
    ap.add_argument("--port", type=int, default=DEFAULT_PORT, help="web viewer port (HTTP)")
    ap.add_argument("--grpc-port", type=int, default=DEFAULT_GRPC_PORT,
                    help="port the page reads the data from (gRPC)")
    ap.add_argument("--save", metavar="FILE.rrd", help="write a recording instead of serving")
    ap.add_argument("--duration", type=float,
                    help="--live: stop after this many seconds (default: until Ctrl-C)")
    ap.add_argument("--jpeg-quality", type=int, default=0,
                    help="store camera images as JPEG of this quality (1-100): a tenth of the "
                         "memory for long live sessions; 0 (default): raw")
    ap.add_argument("--memory-limit", default="2GiB",
                    help="data the server keeps for late viewers (oldest dropped first)")
    args = ap.parse_args(argv)

    import rerun as rr

    from xr1_policy_node.viz.layout import blueprint
    from xr1_policy_node.viz.rerun_log import RerunLogger

    if args.bag is not None:
        from xr1_msgs_py.bag.reader import mcap_file

        try:
            mcap_file(args.bag)
        except (OSError, ValueError) as e:
            print(f"viz: {args.bag}: {e}", file=sys.stderr)
            return 2
    bp = blueprint(playing=args.bag is not None)
    rr.init("xr1_viz", spawn=False)
    if args.save:
        rr.save(args.save, default_blueprint=bp)
    else:
        for port, flag in ((args.port, "--port"), (args.grpc_port, "--grpc-port")):
            if why := check_port(port, flag):
                print(why, file=sys.stderr)
                return 2
        uri = rr.serve_grpc(grpc_port=args.grpc_port, default_blueprint=bp,
                            server_memory_limit=args.memory_limit)
        rr.serve_web_viewer(web_port=args.port, open_browser=False, connect_to=uri)
        print(f"viz: open {viewer_url(args.port, uri)}", flush=True)
    logger = RerunLogger(jpeg_quality=args.jpeg_quality)
    stop = {"now": False}

    def leave(signum, _frame) -> None:
        stop["now"] = True
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, leave)
    signal.signal(signal.SIGINT, leave)
    try:
        if args.bag is not None:
            from xr1_policy_node.viz.sources import read_bag

            counts = read_bag(args.bag, logger.log, args.namespace)
            total = sum(counts.values())
            print(f"viz: {args.bag}: {total} messages on {len(counts)} topics"
                  + ("" if any("/xr1/plan/" in t for t in counts)
                     else " (no plan topics: recorded before they existed, or publish_plans off)"),
                  flush=True)
            if args.save:
                return 0
            while not stop["now"]:  # the page reads from this process: keep serving
                time.sleep(0.5)
        else:
            from xr1_policy_node.viz.sources import LiveSource

            live = LiveSource(logger.log, args.namespace,
                              on_first=lambda t: print(f"viz: receiving {t}", flush=True))
            print(f"viz: live, namespace {args.namespace or '(first seen)'}", flush=True)
            try:
                live.spin(args.duration)
            finally:
                print(f"viz: {sum(logger.counts.values())} messages from "
                      f"{len(live.subscribed)} topics (namespace {live.namespace})", flush=True)
                live.close()
    except KeyboardInterrupt:
        pass
    finally:
        rr.disconnect()
    return 0


if __name__ == "__main__":
    sys.exit(main())
