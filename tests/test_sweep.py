"""Design sweeps: the same table on every engine (serial, LocalCluster, an external Dask
scheduler with two workers on 127.0.0.1), failed candidates as rows, resume after an
interrupted sweep, the generated-C metrics, and the command line's bad input."""
import csv
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from conftest import ROOT

CLI = [sys.executable, os.path.join(ROOT, "cli.py")]
#: 8 cheap candidates on amb_cone: alpha = 0 is refused by the design (2 failed rows).
CONE = ["sweep", "amb_cone", "--grid", "alpha=0,0.2,0.5,0.8", "--grid", "rho=1,3",
        "--metrics", "radius,sens"]
#: 8 candidates on amb_1dof with the nonlinear load-step and impact runs.
ONE = ["sweep", "amb_1dof", "--grid", "alpha=0.2,0.4,0.6,0.8", "--grid", "rho=0.5,2",
       "--metrics", "radius,load,impact"]


def env(**extra):
    e = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    e.pop("DASK_SCHEDULER_ADDRESS", None)
    e.update(extra)
    return e


def cli(*args, timeout=600, **extra):
    return subprocess.run(CLI + list(args), capture_output=True, text=True, cwd=ROOT,
                          timeout=timeout, env=env(**extra))


def read(out):
    with open(os.path.join(out, "results.csv"), encoding="utf-8") as fh:
        text = fh.read()
    return text, list(csv.DictReader(text.splitlines()))


def parquet(out):
    pq = pytest.importorskip("pyarrow.parquet")
    return pq.read_table(os.path.join(out, "results.parquet")).to_pylist()


# ----------------------------------------------------------------------------- engines
@pytest.fixture
def dask_cluster(tmp_path):
    """A ``dask scheduler`` and a ``dask worker`` with two single-threaded processes on
    127.0.0.1, started and stopped by this test; yields the scheduler address."""
    pytest.importorskip("distributed")
    sfile = tmp_path / "scheduler.json"
    common = ["--host", "127.0.0.1", "--no-dashboard"]
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", *common,
                               "--port", "0", "--scheduler-file", str(sfile)],
                              cwd=tmp_path, env=env(), stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60
        while not sfile.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(sfile.read_text())["address"]
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", *common, "--nworkers", "2",
             "--nthreads", "1", "--scheduler-file", str(sfile)], cwd=tmp_path, env=env(),
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from distributed import Client
        with Client(address, timeout="30s") as c:
            c.wait_for_workers(2, timeout=120)
        yield address
    finally:
        for p in reversed(procs):
            p.send_signal(signal.SIGINT)
        for p in reversed(procs):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def test_local_cluster_external_scheduler_and_serial_give_the_same_table(tmp_path,
                                                                         dask_cluster):
    local, ext, ser = (str(tmp_path / k) for k in ("local", "external", "serial"))
    a = cli(*CONE, "--out", local, "--workers", "2", OFMPC_PROGRESS="1")
    assert a.returncode == 0, a.stderr
    assert "8/8" in a.stderr                    # the progress bar, forced on in a log
    b = cli(*CONE, "--out", ext, "--scheduler", dask_cluster, "--json", OFMPC_PROGRESS="1")
    assert b.returncode == 0, b.stderr
    assert "8/8" not in b.stderr                # --json: quiet
    summary = json.loads(b.stdout)
    assert summary["engine"] == dask_cluster and summary["workers"] == 2
    c = cli(*CONE, "--out", ser, "--scheduler", "serial", "--json")
    assert c.returncode == 0, c.stderr
    text, rows = read(local)
    assert read(ext)[0] == text and read(ser)[0] == text
    assert parquet(ext) == parquet(local) == parquet(ser)
    assert len(rows) == 8
    failed = [r for r in rows if r["status"] == "failed"]
    assert [r["alpha"] for r in failed] == ["0", "0"]
    for r in failed:
        assert r["error"].startswith("design: P: the MPC does not stabilise the plant")
        assert r["radius"] == "" and r["sens_peak_dB"] == ""
    assert [f["id"] for f in summary["failed"]] == [0, 1]
    ok = [r for r in rows if r["status"] == "ok"]
    assert all(float(r["radius"]) < 1 and r["iso_zone"] for r in ok)
    best = summary["best"]
    assert rows[best["id"]]["best"] == "True" and rows[best["id"]]["pareto"] == "True"
    with open(best["design"], encoding="utf-8") as fh:
        design = json.load(fh)
    assert design["overrides"] == best["settings"]
    with open(best["settings_file"], encoding="utf-8") as fh:
        assert json.load(fh) == best["settings"]


def test_an_interrupted_sweep_resumes_and_ends_with_the_uninterrupted_table(tmp_path):
    from ofmpc_gen.sweep import SweepSpec, run_sweep
    from ofmpc_gen.sweep.space import parse_axes
    out = str(tmp_path / "resumed")
    rows_dir = os.path.join(out, "rows")
    proc = subprocess.Popen(CLI + ONE + ["--out", out, "--scheduler", "serial"], cwd=ROOT,
                            env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def rows_done() -> int:      # finished rows only: the writer's temporary files do not count
        return len([f for f in os.listdir(rows_dir) if f.endswith(".json")]) \
            if os.path.isdir(rows_dir) else 0
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and proc.poll() is None and rows_done() < 3:
            time.sleep(0.05)
    finally:
        proc.kill()                              # as hard as an interruption gets
        proc.wait()
    done_before = rows_done()
    assert 3 <= done_before < 8, "the sweep finished before it could be interrupted"
    r = cli(*ONE, "--out", out, "--workers", "2", "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["resumed"] == done_before and s["ran"] == 8 - done_before
    again = json.loads(cli(*ONE, "--out", out, "--json").stdout)
    assert again["resumed"] == 8 and again["ran"] == 0          # nothing left: no cluster
    ref = str(tmp_path / "reference")
    spec = SweepSpec(plant="amb_1dof", axes=tuple(parse_axes(["alpha=0.2,0.4,0.6,0.8",
                                                               "rho=0.5,2"], None)),
                     groups=("radius", "load", "impact"))
    run_sweep(spec, ref, scheduler="serial")
    text, rows = read(out)
    assert read(ref)[0] == text
    assert all(r["status"] == "ok" for r in rows)
    for r in rows:
        assert 0 < float(r["load_peak_rel"]) < 1 and 0 < float(r["load_settle_s"]) < 2
        assert 0 < float(r["impact_peak_rel"]) < 1 and float(r["impact_settle_s"]) > 0


# ----------------------------------------------------------------------------- parallel_map
def test_certification_batches_and_monte_carlo_draws_on_the_dask_engine():
    distributed = pytest.importorskip("distributed")
    import numpy as np
    from ofmpc_gen.certify.instances import exact_solutions, reference_problem, sample_instances
    from ofmpc_gen.sim.scenarios.faults_mc import MC_PARAMS, draws, run_draws
    from ofmpc_gen.workers import use_engine
    prob = reference_problem("amb_cone")
    gs = sample_instances(prob, 240, seed=3)
    ref = exact_solutions(prob, gs)
    par = dict(MC_PARAMS, draw_s=0.03)
    pairs = draws(30, 6, 20.0, 30.0)
    with use_engine("serial"):
        mc_ref = run_draws(pairs, par, {}, None, True)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client, use_engine("dask", client):
        assert np.array_equal(sample_instances(prob, 240, seed=3), gs)
        got = exact_solutions(prob, gs)
        mc = run_draws(pairs, par, {}, None, True)
    assert all(np.array_equal(a.z, b.z) for a, b in zip(got, ref))
    assert json.dumps(mc, sort_keys=True) == json.dumps(mc_ref, sort_keys=True)  # NaN too


def test_the_process_engine_is_the_default_and_gives_the_serial_result(monkeypatch):
    from ofmpc_gen.workers import engine, parallel_map, use_engine
    monkeypatch.delenv("OFMPC_ENGINE", raising=False)
    assert engine() == "process"
    items = list(range(500))
    with use_engine("serial"):
        serial = parallel_map(float.__abs__, [float(-i) for i in items], min_chunk=100)
    assert parallel_map(float.__abs__, [float(-i) for i in items], min_chunk=100) == serial
    monkeypatch.setenv("OFMPC_ENGINE", "gpu")
    from ofmpc_gen.errors import DesignError
    with pytest.raises(DesignError, match="OFMPC_ENGINE"):
        engine()


# ----------------------------------------------------------------------------- generated C
def test_generate_certifies_and_measures_each_candidate(tmp_path):
    import shutil
    if not all(shutil.which(t) for t in ("valgrind", "qemu-system-arm", "arm-none-eabi-gcc")):
        pytest.skip("valgrind, qemu-system-arm and arm-none-eabi-gcc are needed")
    out = str(tmp_path / "gen")
    r = cli("sweep", "amb_1dof", "--grid", "alpha=0.6", "--metrics", "radius,x86,m4f",
            "--generate", "--scheduler", "serial", "--out", out, "--json")
    assert r.returncode == 0, r.stderr
    _, rows = read(out)
    row = rows[0]
    assert row["status"] == "ok", row["error"]
    assert int(row["qp_iter_double"]) >= 1 and int(row["qp_iter_float"]) >= 1
    assert 1000 < int(row["x86_step_instr"]) < 10 ** 6
    assert 1000 < int(row["m4f_step_instr"]) < 10 ** 6
    assert 1000 < int(row["m4f_flash_bytes"]) < 10 ** 6
    folder = os.path.join(out, "gen", row["key"])
    assert os.path.isfile(os.path.join(folder, "certificate.json"))
    assert not [f for f in os.listdir(os.path.join(out, "gen")) if f.startswith(".work")]


# ----------------------------------------------------------------------------- bad input
BAD = [
    (["--grid", "foo=1,2"], "foo"),
    (["--grid", "alpha"], "--grid"),
    (["--grid", "alpha=0.1:0.5"], "--grid"),
    (["--grid", "alpha=0.1,0.2", "--grid", "alpha=0.3"], "--grid"),
    (["--random", "0", "--grid", "alpha=0.1:0.5"], "--random"),
    (["--metrics", "radius,bogus"], "--metrics"),
    (["--metrics", "x86"], "--metrics"),
    (["--pareto", "iso_zone"], "--pareto"),
    (["--best", "m4f_step_instr"], "--best"),
    (["--scheduler", "somewhere:8786"], "--scheduler"),
    (["--workers", "0"], "--workers"),
    (["--scheduler", "serial", "--workers", "2"], "--workers"),
    (["--mc-draws", "0"], "--mc-draws"),
    (["--set", "M=31"], "M"),
]


@pytest.mark.parametrize("extra, field", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_sweep_bad_input_exit_2_one_line(extra, field, tmp_path):
    r = cli("sweep", "amb_cone", "--out", str(tmp_path / "s"), *extra, timeout=60)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {field}:"), r.stderr
    assert not (tmp_path / "s").exists()        # checked before any work


def test_sweep_refuses_mc_off_the_cone_and_a_foreign_out_folder(tmp_path):
    r = cli("sweep", "amb_1dof", "--metrics", "mc", "--out", str(tmp_path / "s"))
    assert r.returncode == 2 and r.stderr.startswith("error: --metrics: mc")
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    r = cli("sweep", "amb_1dof", "--out", str(tmp_path / "busy"))
    assert r.returncode == 2 and r.stderr.startswith("error: --out:"), r.stderr


def test_grid_values_ranges_and_keys():
    from ofmpc_gen.sweep.space import candidate_key, candidates, parse_axes, split_top
    assert split_top("[0.4,0.2],0.3,dare") == ["[0.4,0.2]", "0.3", "dare"]
    axes = parse_axes(["alpha=[0.4,0.2,0.2,0.2,0.2],0.3", "P=Q,dare"], None)
    cands = candidates(axes, {"N": 20})
    assert len(cands) == 4 and cands[0] == {"N": 20, "alpha": [0.4, 0.2, 0.2, 0.2, 0.2],
                                            "P": "Q"}
    rnd = parse_axes(["alpha=0.1:0.9", "rho=0.1:10:log", "M=2,3"], 5)
    a, b = candidates(rnd, {}, 5, seed=1), candidates(rnd, {}, 5, seed=1)
    assert a == b and len(a) == 5
    assert all(0.1 <= c["alpha"] <= 0.9 and 0.1 <= c["rho"] <= 10 and c["M"] in (2, 3)
               for c in a)
    k = candidate_key("amb_cone", {"alpha": 0.2}, 6, {"groups": ["radius"]})
    assert k == candidate_key("amb_cone", {"alpha": 0.2}, 6, {"groups": ["radius"]})
    assert k != candidate_key("amb_cone", {"alpha": 0.2}, 7, {"groups": ["radius"]})


def test_cli_help_stays_light():
    code = ("import sys, time; t = time.time(); sys.argv = ['cli.py', 'sweep', '--help']\n"
            "from ofmpc_gen.cli.parser import parser\n"
            "try:\n    parser().parse_args(sys.argv[1:])\nexcept SystemExit:\n    pass\n"
            "print([m for m in ('dask', 'distributed', 'pyarrow', 'tqdm', 'matplotlib') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         timeout=60, env=env())
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout + out.stderr
