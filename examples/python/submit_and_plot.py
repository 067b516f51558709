#!/usr/bin/env python3
"""Submit a case to a bemdem server, follow it, and plot (or print) a probe.

    pip install grpcio grpcio-tools            # matplotlib too, for the plot
    dem-runner serve --store STORE --listen 127.0.0.1:50051 &
    python3 examples/python/submit_and_plot.py --server 127.0.0.1:50051 \
        --case data/cases/cavity-bem.toml --operators ID --probe A.ur --png A.png

The stubs are generated from proto/proto/bemdem/v1/bemdem.proto at start-up with grpcio-tools,
so the example always matches the server's API. With --token-file, every call carries
`authorization: Bearer TOKEN`. Prints the job id, then `t value` lines of the probe unless a PNG
is asked for (and matplotlib is there).
"""
import argparse
import importlib
import pathlib
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[2]
PROTO_DIR = ROOT / "proto" / "proto"


def load_stubs():
    from grpc_tools import protoc

    out = tempfile.mkdtemp(prefix="bemdem-stubs-")
    proto = PROTO_DIR / "bemdem" / "v1" / "bemdem.proto"
    include = pathlib.Path(importlib.import_module("grpc_tools").__file__).parent / "_proto"
    rc = protoc.main(["protoc", f"-I{PROTO_DIR}", f"-I{include}", f"--python_out={out}",
                      f"--grpc_python_out={out}", str(proto)])
    if rc != 0:
        sys.exit(f"protoc failed on {proto}")
    sys.path.insert(0, out)
    try:
        # The bemdem Python package (python/) is installed: the stubs' package bemdem.v1 is
        # found beside it, in the generated directory.
        import bemdem

        bemdem.__path__.append(str(pathlib.Path(out) / "bemdem"))
    except ImportError:
        pass  # bemdem.v1 is then a namespace package in the generated directory
    return importlib.import_module("bemdem.v1.bemdem_pb2"), importlib.import_module("bemdem.v1.bemdem_pb2_grpc")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--server", default="127.0.0.1:50051")
    ap.add_argument("--case", required=True)
    ap.add_argument("--operators", required=True, help="operator set id (dem-runner operators)")
    ap.add_argument("--set", action="append", default=[], help="key=value override (repeatable)")
    ap.add_argument("--probe", default="A.ur")
    ap.add_argument("--png", help="write the plot here (needs matplotlib)")
    ap.add_argument("--token-file")
    args = ap.parse_args()

    import grpc

    pb, rpc = load_stubs()
    metadata = []
    if args.token_file:
        metadata = [("authorization", "Bearer " + pathlib.Path(args.token_file).read_text().strip())]
    stub = rpc.BemdemStub(grpc.insecure_channel(args.server))
    job = stub.SubmitJob(pb.SubmitJobRequest(case_toml=pathlib.Path(args.case).read_text(),
                                             operator_id=args.operators, overrides=args.set),
                         metadata=metadata).job_id
    print(job, flush=True)
    last = None
    for status in stub.WatchJob(pb.WatchJobRequest(job_id=job), metadata=metadata):
        last = status
    if last.state != pb.JOB_STATE_DONE:
        sys.exit(f"job {job} ended in state {last.state}: {last.reason}")
    summary = None
    for part in stub.GetResult(pb.GetResultRequest(job_id=job), metadata=metadata):
        if part.HasField("summary"):
            summary = part.summary
    series = {p.name: list(p.values) for p in summary.probes}
    if args.probe not in series:
        sys.exit(f"no probe {args.probe}; the run has {', '.join(series)}")
    t, u = list(summary.times), series[args.probe]
    if args.png:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        plt.plot(t, u, label=args.probe)
        plt.xlabel("t [s]")
        plt.ylabel("u [m]")
        plt.legend()
        plt.savefig(args.png, dpi=120)
    else:
        for ti, ui in zip(t, u):
            print(f"{ti:.6g} {ui:.9g}")


if __name__ == "__main__":
    main()
