"""bemdem.run against the binary: the same probes, bit for bit; results.h5 read back; progress,
threads and Ctrl-C."""

import _thread
import signal
import threading
import time

import numpy as np
import pytest

import bemdem
from conftest import CASES, read_probes_csv, run_binary, same_bits

ROD = CASES / "rod-dem.toml"
CAVITY = CASES / "cavity-coupled-20cm.toml"


def assert_same_as_binary(result, out_dir):
    columns, t, probes = read_probes_csv(out_dir / "probes.csv")
    assert columns == result.columns
    assert same_bits(result.t, t)
    for c in columns:
        assert same_bits(result.probes[c], probes[c]), c
    # probe_velocity.csv: the velocity of each column, C.ux -> C.vx, the same bits as result.velocity.
    v_columns, _, velocity = read_probes_csv(out_dir / "probe_velocity.csv")
    assert v_columns == [c[: c.rindex(".") + 1] + "v" + c[c.rindex(".") + 2 :] for c in columns]
    for c, v in zip(columns, v_columns):
        assert same_bits(result.velocity[c], velocity[v]), c


def test_the_dem_only_rod_gives_the_binarys_probes_bitwise(tmp_path):
    result = bemdem.run(ROD)
    run_binary(ROD, tmp_path / "bin")
    assert_same_as_binary(result, tmp_path / "bin")
    # Against the analytic solution as the binary reports it (DESIGN §10: regular lattice, f_e = 2/D).
    e = result.errors["tip.ux"]
    assert e.rms < 0.01 and e.max < 0.05
    assert result.summary["run"]["particles"] == 891
    assert result.frames.position.shape == (21, 891, 2)
    assert same_bits(result.analytic["tip.ux"], bemdem.read_results(tmp_path / "bin").analytic["tip.ux"])


def test_the_coupled_cavity_gives_the_binarys_probes_bitwise(tmp_path, cavity_store):
    store, ops = cavity_store
    assert ops.metadata["kind"] == "coupled" and ops.path.parent == store
    result = bemdem.run(CAVITY, operators=ops)
    run_binary(CAVITY, tmp_path / "bin", "--operators", str(ops.path))
    assert_same_as_binary(result, tmp_path / "bin")
    assert result.columns == ["A.ur", "B.ur", "C.ux", "C.uy"]
    # results.h5 read back keeps the run's column order.
    assert bemdem.read_results(tmp_path / "bin").columns == result.columns
    assert result.summary["run"]["operator_file"]["fingerprint"] == ops.id
    # The store reuses the file on a second build.
    again = bemdem.build_operators(CAVITY, store=store)
    assert again.reused and again.id == ops.id


def test_out_writes_the_binarys_folder_and_read_results_reads_it_back(tmp_path):
    result = bemdem.run(ROD, set={"time.duration": 1e-3}, out=tmp_path / "run")
    for name in ["probes.csv", "summary.json", "results.h5", "frames.pvd"]:
        assert (tmp_path / "run" / name).exists(), name
    back = bemdem.read_results(tmp_path / "run")
    assert back.columns == result.columns
    assert same_bits(back.t, result.t)
    assert same_bits(back.probes["tip.ux"], result.probes["tip.ux"])
    assert same_bits(back.velocity["tip.ux"], result.velocity["tip.ux"])
    assert same_bits(back.frames.velocity, result.frames.velocity)
    assert list(back.frames.step) == list(result.frames.step)
    assert back.errors == result.errors
    assert back.summary == result.summary
    assert same_bits(back.energy["residual"], result.energy["residual"])
    assert abs(result.energy["residual"][-1]) < 0.01 * result.energy["work_of_loads"][-1]


def test_results_are_the_same_bits_for_any_thread_count(cavity_store):
    _, ops = cavity_store
    one = bemdem.run(CAVITY, operators=ops, threads=1, set={"time.duration": 0.1})
    two = bemdem.run(CAVITY, operators=ops, threads=2, set={"time.duration": 0.1})
    for c in one.columns:
        assert same_bits(one.probes[c], two.probes[c]), c


def test_progress_is_reported_and_an_exception_in_it_stops_the_run():
    seen = []
    bemdem.run(ROD, progress=lambda step, steps: seen.append((step, steps)))
    assert seen and all(steps == 5000 for _, steps in seen)
    assert seen[-1][0] <= 5000 and [s for s, _ in seen] == sorted(s for s, _ in seen)

    class Enough(Exception):
        pass

    def stop(step, steps):
        raise Enough()

    with pytest.raises(Enough):
        bemdem.run(ROD, set={"time.duration": 0.5}, progress=stop)


def test_ctrl_c_stops_a_run_cleanly_and_writes_nothing(tmp_path):
    # A process started in the background by a shell without job control ignores SIGINT, and
    # interrupt_main then does nothing: install Python's own handler, as a terminal session has.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        # 500 000 steps (about 20 s); the interrupt comes after 0.3 s.
        timer = threading.Timer(0.3, _thread.interrupt_main)
        timer.start()
        t0 = time.monotonic()
        with pytest.raises(KeyboardInterrupt):
            bemdem.run(ROD, set={"time.duration": 0.5}, out=tmp_path / "run")
        assert time.monotonic() - t0 < 5.0
        assert not (tmp_path / "run").exists()
    finally:
        signal.signal(signal.SIGINT, previous)
    # The package still works afterwards.
    assert len(bemdem.run(ROD, set={"time.duration": 1e-4}).t) == 101


def test_run_errors_are_exceptions_not_panics(tmp_path):
    with pytest.raises(bemdem.RunError, match="critical time step"):
        bemdem.run(ROD, set={"time.dt": 5e-6})
    with pytest.raises(bemdem.OperatorError):
        bemdem.run(CAVITY, operators=tmp_path / "missing.h5")
    with pytest.raises(ValueError):
        bemdem.run(ROD, threads=0)
    with pytest.raises(ValueError):
        bemdem.run(ROD, coupling="sideways")


def test_operators_describe_a_file(cavity_store):
    _, ops = cavity_store
    same = bemdem.Operators.open(ops.path)
    assert same.id == ops.id
    m = same.metadata
    assert m["cq_method"] == "bdf2" and m["steps"] == 600 and m["dt"] == 1e-3
    assert m["size_bytes"] > 0


def test_max_memory_refuses_a_case_before_it_starts_naming_the_key():
    with pytest.raises(bemdem.CaseError) as e:
        bemdem.run(ROD, max_memory="1KiB")
    assert e.value.file == str(ROD) and "above the limit" in str(e.value)
    with pytest.raises(ValueError, match="max_memory"):
        bemdem.run(ROD, max_memory="a lot")
    assert len(bemdem.run(ROD, set={"time.duration": 1e-4}, max_memory=8e9).t) == 101
