"""bemdem.Client against a real `dem-runner serve` on 127.0.0.1, port 0."""

import subprocess

import pytest

import bemdem
from conftest import CASES, binary, read_probes_csv, same_bits

CAVITY = CASES / "cavity-coupled-20cm.toml"


@pytest.fixture()
def server(cavity_store):
    store, ops = cavity_store
    proc = subprocess.Popen(
        [str(binary("dem-runner")), "serve", "--store", str(store), "--listen", "127.0.0.1:0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        line = proc.stdout.readline()
        assert line.startswith("listening on "), line
        yield line.split()[-1], ops
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def test_a_job_round_trip_gives_the_local_runs_probes(server, tmp_path):
    address, ops = server
    client = bemdem.Client(address)
    assert [o["id"] for o in client.operators()] == [ops.id]
    case = bemdem.Case.load(CAVITY, set={"time.duration": 0.1})
    job = client.submit(case, ops.id)
    states = []
    last = client.watch(job, callback=lambda s: states.append(s["state"]))
    assert last["state"] == "done", last
    assert states[-1] == "done"
    summary = client.fetch(job, tmp_path / "job")
    assert '"errors_vs_analytic"' in summary
    columns, t, probes = read_probes_csv(tmp_path / "job" / "probes.csv")
    local = bemdem.run(case, operators=ops)
    assert columns == local.columns and same_bits(t, local.t)
    for c in columns:
        assert same_bits(probes[c], local.probes[c]), c
    assert any(j["job_id"] == job for j in client.jobs())
    assert client.status(job)["state"] == "done"


def test_a_refused_job_is_a_service_error_with_its_code(server):
    address, ops = server
    client = bemdem.Client(f"http://{address}")
    with pytest.raises(bemdem.ServiceError) as e:
        client.submit(CAVITY.read_text(), ops.id, overrides=["contact.f_e=-1"])
    assert e.value.code == "InvalidArgument" and "contact.f_e" in str(e.value)
    with pytest.raises(bemdem.ServiceError) as e:
        client.status("0123456789abcdef")  # well formed, never submitted
    assert e.value.code == "NotFound"
    with pytest.raises(bemdem.ServiceError) as e:
        client.status("../etc")
    assert e.value.code == "InvalidArgument"


def test_connecting_to_nothing_fails_clearly():
    with pytest.raises(bemdem.ServiceError) as e:
        bemdem.Client("127.0.0.1:1")
    assert "127.0.0.1:1" in str(e.value) and e.value.code is None
