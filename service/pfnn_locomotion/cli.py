"""`pfnn-locomotion`: the engine without a DCC. Subcommands: demo, animate, cycle, crowd, serve, weights, export-onnx.

Requests and responses are the service's protobuf messages; files use protobuf's JSON mapping.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from . import __version__
from .client.quality import report_lines
from .engine.errors import Cancelled, RequestError
from .io.optional import require


def _progress_bar(label: str):
    """A progress line on stderr: redrawn in place on a terminal, every 10% in a log."""
    start = time.perf_counter()
    tty = sys.stderr.isatty()
    last = {"t": 0.0, "decile": -1}

    def draw(name: str, done: float, final: bool, decile: int, detail: str) -> None:
        """Redraw the bar at `done` (0-1): on a terminal at most every 0.1 s, in a log when `decile` changes."""
        now = time.perf_counter()
        if not final and ((tty and now - last["t"] < 0.1) or (not tty and decile == last["decile"])):
            return
        last["t"], last["decile"] = now, decile
        filled = int(30 * min(done, 1.0))
        cr = "\r" if tty else ""
        sys.stderr.write(f"{cr}{name} [{'#' * filled}{'.' * (30 - filled)}] {detail}")
        if final or not tty:
            sys.stderr.write("\n")
        sys.stderr.flush()

    def show(p):
        elapsed = time.perf_counter() - start
        if p.planning_total and not p.frames_done:  # avoidance planning before the first frame
            done = p.planned / p.planning_total
            detail = f"{p.planned}/{p.planning_total} characters ({elapsed:.0f} s)"
            # planning's deciles apart from the frames'
            return draw("planning avoidance", done, p.planned >= p.planning_total, int(10 * done) - 20, detail)
        total = max(p.frames_total, 1)
        final = p.frames_done >= total and p.characters_done >= p.characters_total
        rate = p.frames_done / max(elapsed, 1e-9)
        detail = (
            f"{p.frames_done}/{total} frames ({p.characters_done}/{p.characters_total} characters, {rate:.0f} frames/s)"
        )
        draw(label, p.frames_done / total, final, int(10 * p.frames_done / total), detail)

    return show


def load_request(path: str):
    from google.protobuf import json_format

    from .proto import locomotion_pb2 as pb

    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise RequestError("REQUEST", f"cannot read {path}: {exc.strerror}") from None
    try:
        return json_format.Parse(text, pb.AnimateRequest())
    except json_format.ParseError as exc:
        raise RequestError("REQUEST", f"{path} is not an AnimateRequest in protobuf JSON: {exc}") from None


def _animate(request, args):
    if getattr(args, "server", None) and "," in args.server:  # several targets: the crowd client shards
        from .crowd_cli import animate_remote

        return animate_remote(request, args, _progress_bar("animating (crowd)"))
    if getattr(args, "server", None):
        from .client import LocomotionClient

        token = Path(args.token_file).read_text().strip() if args.token_file else None
        tls = args.tls_ca or None
        client = LocomotionClient(
            args.server, token=token, tls=tls, server_name=args.server_name, allow_insecure_token=args.insecure
        )
        return client.animate(request, progress=_progress_bar("animating (remote)"))
    from .codec import Locomotion

    return Locomotion(weights=args.weights).animate(request, progress=_progress_bar("animating"))


def _paths(value) -> list[str]:
    if not value:
        return []
    return [str(value)] if isinstance(value, str | Path) else [str(v) for v in value]


def mesh_dir(weights=None) -> Path:
    """The folder of the demo character's mesh (`network/character_vertices.bin` next to the weights)."""
    from .engine import weights as weights_mod

    try:
        return weights_mod.resolve_data_file("network/character_vertices.bin", weights).parent
    except weights_mod.WeightsError as exc:
        raise RequestError("WITH_MESH", f"the demo character's mesh is not next to the weights: {exc}") from None


def check_output_names(out=None, preview=None) -> None:
    """Fail before animating when an output's suffix names no format that is written."""
    from .io.export import ANIMATION_SUFFIXES, PREVIEW_SUFFIXES, check_suffix

    for p in _paths(out):
        check_suffix(p, ANIMATION_SUFFIXES, "OUT")
    for p in _paths(preview):
        check_suffix(p, PREVIEW_SUFFIXES, "PREVIEW")


def write_previews(results, paths_xz, heights_fn, previews, note="") -> list[str]:
    """Still (`.png`) and moving (`.gif`, `.mp4`) previews; a moving one is listed with its stride and rate."""
    written = []
    for p in _paths(previews):
        if p.lower().endswith(".png"):
            preview = require(".preview", "PREVIEW", "a preview picture")
            preview.render_preview(results, paths_xz, heights_fn, p, title=note)
            written.append(p)
        else:
            preview_anim = require(".preview_anim", "PREVIEW", "a moving preview")
            t0 = time.perf_counter()
            info = preview_anim.render_animation(results, paths_xz, heights_fn, p, title=note)
            written.append(
                f"{p} ({info['frames']} frames: every {info['stride']} of {results[0].fps} fps, "
                f"plays at {info['fps']:g} fps; drawn in {time.perf_counter() - t0:.1f} s)"
            )
    return written


def write_outputs(request, response, out=None, out_json=None, out_preview=None, note="", mesh=None):
    """Write the response: `out` animation file(s) by extension (.bvh, .glb/.gltf, .usd/.usda/.usdc),
    `out_json` the response as JSON, `out_preview` preview(s) (.png, .gif, .mp4); `mesh` is the folder of
    the demo mesh to skin into glTF files. Returns what was written."""
    import numpy as np
    from google.protobuf import json_format

    from .codec.request import decode_terrain
    from .io.motion import motion_from_result

    written = []
    motions = [motion_from_result(res) for res in response.characters]
    for p in _paths(out):
        written += write_animation_file(p, motions, mesh)
    if out_json:
        Path(out_json).write_text(json.dumps(json_format.MessageToDict(response, preserving_proto_field_name=True)))
        written.append(out_json)
    if out_preview:
        terrain = decode_terrain(request.terrain if request.HasField("terrain") else None)
        paths = [np.asarray(c.path_xz_cm).reshape(-1, 2) for c in request.characters]
        written += write_previews(list(response.characters), paths, terrain.heights, out_preview, note)
    return written


def cmd_animate(args) -> int:
    check_output_names(args.out, args.preview)
    request = load_request(args.request)
    mesh = mesh_dir(args.weights) if args.with_mesh else None
    response = _animate(request, args)
    written = write_outputs(request, response, args.out, args.json, args.preview, mesh=mesh)
    _summary(response, written)
    return 0


def _summary(response, written):
    for res in response.characters:
        warn = f"  warnings: {'; '.join(res.warnings)}" if res.warnings else ""
        print(f"{res.id}: {res.frame_count} frames at {res.fps} fps{warn}")
        for line in report_lines(res.quality if res.HasField("quality") else None):
            print(f"  {line}")
    st = response.stats
    if st.seconds:
        print(
            f"{st.character_frames} character-frames in {st.seconds:.2f} s "
            f"({st.character_frames / max(st.seconds, 1e-9):.0f} per second)"
        )
    for w in written:
        print(f"wrote {w}")


def cmd_demo(args) -> int:
    from .scenes import demo_request

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    request, note = demo_request(args.weights)
    from google.protobuf import json_format

    (out / "demo_request.json").write_text(json_format.MessageToJson(request, preserving_proto_field_name=True))
    print(f"demo scene: walk, jog, stand, crouch, walk along an S-curve over {note}")
    response = _animate(request, args)
    try:
        mesh = mesh_dir(args.weights)
    except RequestError:
        mesh = None  # the glTF then has the skeleton only
    animations = [out / "demo.bvh", out / "demo.glb", out / "demo.usda"]
    previews = [out / "demo.png", out / "demo.gif"]
    written = write_outputs(request, response, animations, out / "demo.json", previews, note="demo", mesh=mesh)
    _summary(response, [str(out / "demo_request.json")] + written)
    return 0


def cmd_cycle(args) -> int:
    import numpy as np

    from .io.cycle import make_cycle
    from .io.export import result_of_motion
    from .scenes import cycle_request, result_arrays

    check_output_names(args.out, args.preview)
    mesh = mesh_dir(args.weights) if args.with_mesh else None
    request = cycle_request(args.gait, fps=args.fps, scale=args.scale)
    res = _animate(request, args).characters[0]
    run = result_arrays(res)
    c = make_cycle(run, id=args.gait, fps=res.fps, root_motion=args.root_motion)
    written = []
    for p in args.out:
        written += write_animation_file(p, [c.motion], mesh)
    flat = lambda xz: np.zeros(np.shape(xz)[:-1])  # noqa: E731  (the run is on flat ground)
    loop = result_of_motion(c.motion, run["contacts"][c.start_frame : c.end_frame])
    written += write_previews([loop], [], flat, args.preview, note=f"{args.gait} cycle")
    kind = "root motion as a separate channel" if args.root_motion else "in place"
    print(
        f"{args.gait} cycle: frames {c.start_frame}-{c.end_frame - 1} of the run ({c.motion.frame_count} frames, "
        f"{c.cycles} gait cycle{'s' * (c.cycles > 1)}, {c.motion.frame_count / res.fps:.2f} s at {res.fps} fps), {kind}"
    )
    print(
        f"seam: largest joint jump across the loop {c.seam_jump_cm:.2f} cm, inside it {c.max_jump_cm:.2f} cm "
        f"(ratio {c.seam_ratio:.2f}); hips drift per loop before closing {c.drift_cm:.2f} cm"
    )
    for w in written:
        print(f"wrote {w}")
    return 0


def write_animation_file(path, motions, mesh=None) -> list[str]:
    """`io.export.write_animation`, with the demo mesh only where the format carries one (glTF)."""
    from .io.export import write_animation

    return write_animation(path, motions, mesh_dir=mesh if str(path).lower().endswith((".glb", ".gltf")) else None)


def cmd_weights(args) -> int:
    from .engine import weights as w

    if args.action == "verify":
        target = args.dir or str(w.resolve_weights_dir(args.weights))
        rep = w.verify(target, progress=lambda d, t: w.print_progress(d, t, "sha256"))
        print(
            f"{rep.root}: {len(rep.ok)} files match the manifest, {len(rep.missing)} missing, "
            f"{len(rep.mismatched)} mismatched"
        )
        for m in rep.mismatched:
            print(f"  MISMATCH {m}")
        if not rep.weights_ok:
            print("the weights are incomplete or modified: fix with `pfnn-locomotion weights fetch`")
            return 1
        return 0
    if args.action == "link":
        if not args.dir:
            raise RequestError("DIR", "weights link needs the directory to link, e.g. ../shared/pfnn")
        dest = w.link(args.dir)
        print(f"verified and linked {Path(args.dir).resolve()} -> {dest}")
        return 0
    dest = w.fetch(args.base_url, progress=lambda d, t, name: w.print_progress(d, t, name))
    print(f"fetched the release into {dest}")
    return 0


def cmd_export(args) -> int:
    from .engine import onnx_export
    from .engine import weights as w

    weights = w.load(args.weights)
    paths = onnx_export.export_all(weights, Path(args.out), progress=lambda d, t, n: w.print_progress(d, t, n))
    print(
        f"wrote {sum(len(v) for v in paths.values())} models to {args.out} (opset {onnx_export.OPSET}, "
        f"weights {weights.sha256[:12]})"
    )
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="pfnn-locomotion", description=__doc__)
    ap.add_argument("--version", action="version", version=__version__)
    ap.add_argument("--weights", help="weights directory or data root (else PFNN_WEIGHTS, else the user cache)")
    sub = ap.add_subparsers(dest="command", required=True)

    def remote(p):
        p.add_argument(
            "--server",
            help="HOST:PORT of a running service, or several comma-separated (a crowd sharded over them); "
            "default: run the engine in-process",
        )
        p.add_argument("--token-file", help="bearer token for --server")
        p.add_argument("--tls-ca", help="CA certificate (PEM) to trust for a TLS --server")
        p.add_argument("--server-name", help="TLS name to expect when it differs from the --server host")
        p.add_argument(
            "--insecure",
            action="store_true",
            help="send the token without TLS to a --server on another machine (refused otherwise)",
        )

    def outputs(p):
        p.add_argument(
            "--out",
            action="append",
            default=[],
            help="animation file by extension: .bvh (one per character), .glb/.gltf, .usd/.usda/.usdc; repeatable",
        )
        p.add_argument("--preview", action="append", default=[], help=".png still, .gif or .mp4 moving; repeatable")
        p.add_argument("--with-mesh", action="store_true", help="skin the demo character's mesh into glTF files")

    p = sub.add_parser("demo", help="animate the built-in scene: BVH, glTF, USD, JSON, a preview PNG and GIF")
    p.add_argument("--out", default="demo_out")
    remote(p)
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("animate", help="animate a request (AnimateRequest in protobuf JSON)")
    p.add_argument("request")
    outputs(p)
    p.add_argument("--json", help="the AnimateResponse as JSON")
    remote(p)
    p.set_defaults(func=cmd_animate)

    p = sub.add_parser("cycle", help="a loopable cycle of one gait (in place), with its seam error")
    p.add_argument("--gait", choices=["walk", "jog", "crouch"], default="walk")
    p.add_argument("--fps", type=int, default=60, help="output frame rate (default 60)")
    p.add_argument("--scale", type=float, default=1.0, help="character size / network size (default 1)")
    p.add_argument("--root-motion", action="store_true", help="keep the forward motion as a separate root channel")
    outputs(p)
    remote(p)
    p.set_defaults(func=cmd_cycle)

    p = sub.add_parser("weights", help="verify, link or fetch the PFNN weights")
    p.add_argument("action", choices=["verify", "link", "fetch"])
    p.add_argument("dir", nargs="?", help="the directory to verify or link (a data root or network/pfnn)")
    p.add_argument("--base-url", help="fetch from this mirror instead of the pinned upstream commit")
    p.set_defaults(func=cmd_weights)

    p = sub.add_parser("export-onnx", help="export the ONNX models (constant, linear, cubic) to a directory")
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_export)

    from . import crowd_cli

    crowd_cli.add_parser(sub, remote, outputs)

    from .server import main as server_main

    p = sub.add_parser("serve", help="run the gRPC service")
    server_main.add_arguments(p)
    p.set_defaults(func=server_main.run)
    return ap


def main(argv=None) -> int:
    from .client import RemoteError
    from .client.transport import InsecureTokenError
    from .engine.weights import WeightsError

    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (RequestError, WeightsError, InsecureTokenError) as exc:
        sys.stderr.write(f"\nerror: {exc}\n")
        return 2
    except RemoteError as exc:
        sys.stderr.write(f"\nerror from {getattr(args, 'server', 'the server')}: {exc}\n")
        return 1
    except Cancelled:
        sys.stderr.write("\ncancelled\n")
        return 130
    except KeyboardInterrupt:
        sys.stderr.write("\ninterrupted\n")
        return 130


if __name__ == "__main__":
    sys.exit(main())
