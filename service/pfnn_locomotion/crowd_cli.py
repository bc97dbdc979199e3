"""`pfnn-locomotion crowd ...`: crowd jobs in shards (issue 18), the same shards as `client.crowd`.

    crowd plan REQUEST --shards N                     the shards: characters, parts, planned frames
    crowd run REQUEST --shards N --out-dir DIR        animate one shard (--index, else $JOB_COMPLETION_INDEX)
    crowd merge REQUEST DIR --shards N [--out F]...   assemble the shards into one response / BVH, glTF, USD
    crowd animate REQUEST --server a:50051,b:50051    every shard over several servers, retried elsewhere

`run` is the Kubernetes crowd Job's container command (`deploy/k8s/crowd-job.yaml`): each pod animates its
own index and writes `shard-NNNN.pb` (the shard's AnimateResponse, binary protobuf) and `shard-NNNN.json`
(the request's sha256, the shard count and the character indices) atomically, so a pod that fails and runs
again overwrites its own shard only. `merge` checks every shard belongs to this request and shard count.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from .engine.errors import RequestError


def _shards(args, request):
    from .client.crowd import plan_shards

    return plan_shards(request, args.shards, args.max_characters)


def _names(out_dir: Path, index: int) -> tuple[Path, Path]:
    return out_dir / f"shard-{index:04d}.pb", out_dir / f"shard-{index:04d}.json"


def cmd_plan(args) -> int:
    from .cli import load_request

    request = load_request(args.request)
    shards = _shards(args, request)
    for s in shards:
        print(f"shard {s.index}: {len(s.indices)} characters, {s.character_frames} planned character-frames")
    print(f"{len(request.characters)} characters in {len(shards)} shards")
    return 0


def cmd_run(args) -> int:
    from .cli import _animate, load_request
    from .client.crowd import request_digest

    index = args.index if args.index is not None else int(os.environ.get("JOB_COMPLETION_INDEX", "-1"))
    if index < 0:
        raise RequestError("INDEX", "give --index or set JOB_COMPLETION_INDEX (an Indexed Job sets it)")
    request = load_request(args.request)
    shards = _shards(args, request)
    out_dir = Path(args.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    pb_path, meta_path = _names(out_dir, index)
    indices: list[int] = []
    data = b""
    if index < len(shards):  # a crowd with fewer parts than pods leaves the last pods nothing to do
        shard = shards[index]
        indices = list(shard.indices)
        data = _animate(shard.request, args).SerializeToString(deterministic=True)
    meta = {"request_sha256": request_digest(request), "shards": args.shards, "index": index, "indices": indices}
    for path, payload in ((pb_path, data), (meta_path, json.dumps(meta).encode())):
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_bytes(payload)
        tmp.replace(path)  # atomic: a re-run pod replaces its own shard whole
    print(f"shard {index}: {len(indices)} characters -> {pb_path}")
    return 0


def cmd_merge(args) -> int:
    from .cli import _summary, load_request, write_outputs
    from .client.crowd import merge, request_digest
    from .proto import locomotion_pb2 as pb

    request = load_request(args.request)
    shards = _shards(args, request)
    digest = request_digest(request)
    responses = []
    for s in shards:
        pb_path, meta_path = _names(Path(args.dir), s.index)
        if not meta_path.exists():
            raise RequestError("DIR", f"shard {s.index} is missing ({meta_path}); run `crowd run --index {s.index}`")
        meta = json.loads(meta_path.read_text())
        if meta["request_sha256"] != digest or meta["shards"] != args.shards or meta["indices"] != list(s.indices):
            raise RequestError("DIR", f"{meta_path} belongs to another request or shard count")
        responses.append(pb.AnimateResponse.FromString(pb_path.read_bytes()))
    response = merge(request, shards, responses)
    written = write_outputs(request, response, args.out, args.json, args.preview)
    _summary(response, written)
    return 0


def cmd_animate(args) -> int:
    from .cli import _progress_bar, _summary, check_output_names, load_request, write_outputs

    check_output_names(args.out, args.preview)
    request = load_request(args.request)
    response = animate_remote(request, args, _progress_bar("animating (crowd)"))
    written = write_outputs(request, response, args.out, args.json, args.preview)
    _summary(response, written)
    return 0


def animate_remote(request, args, progress=None):
    """`request` over the targets of `--server` (comma-separated, or one DNS name) through CrowdClient."""
    from .client.crowd import CrowdClient, parse_targets

    token = Path(args.token_file).read_text().strip() if getattr(args, "token_file", None) else None
    with CrowdClient(
        parse_targets(args.server),
        per_target=getattr(args, "per_target", 1),
        token=token,
        tls=getattr(args, "tls_ca", None) or None,
        server_name=getattr(args, "server_name", None),
        allow_insecure_token=getattr(args, "insecure", False),
    ) as crowd:
        shards = None
        if getattr(args, "shards", 0):
            from .client.crowd import plan_shards

            shards = plan_shards(request, args.shards, args.max_characters)
        most = getattr(args, "max_characters", 256)
        return crowd.animate(request, progress=progress, shards=shards, max_characters=most)


def add_parser(sub, remote, outputs) -> None:
    """The `crowd` subcommand group; `remote(p)` and `outputs(p)` add cli.py's shared options."""
    p = sub.add_parser("crowd", help="crowd jobs in shards: plan, run one shard, merge, or animate over servers")
    group = p.add_subparsers(dest="crowd_command", required=True)

    def common(q, shards_default=1):
        q.add_argument("request", help="AnimateRequest in protobuf JSON")
        q.add_argument("--shards", type=int, default=shards_default, help="shards to split the crowd into")
        q.add_argument("--max-characters", type=int, default=256, help="characters per shard at most (the servers')")

    q = group.add_parser("plan", help="print the shards of a request")
    common(q)
    q.set_defaults(func=cmd_plan)
    q = group.add_parser("run", help="animate one shard into --out-dir (the crowd Job's command)")
    common(q)
    q.add_argument("--index", type=int, help="the shard (default: $JOB_COMPLETION_INDEX)")
    q.add_argument("--out-dir", required=True, help="where shard-NNNN.pb / .json go")
    remote(q)
    q.set_defaults(func=cmd_run)
    q = group.add_parser("merge", help="assemble the shards of `crowd run` into one response / files")
    common(q)
    q.add_argument("dir", help="the --out-dir of the runs")
    outputs(q)
    q.add_argument("--json", help="the merged AnimateResponse as JSON")
    q.set_defaults(func=cmd_merge)
    q = group.add_parser("animate", help="animate over several servers (--server a:50051,b:50051 or dns:///name)")
    common(q, shards_default=0)
    q.add_argument("--per-target", type=int, default=1, help="shards in flight per server (default 1)")
    outputs(q)
    q.add_argument("--json", help="the AnimateResponse as JSON")
    remote(q)
    q.set_defaults(func=cmd_animate)


if __name__ == "__main__":  # pragma: no cover
    from .cli import main

    sys.exit(main(["crowd", *sys.argv[1:]]))
